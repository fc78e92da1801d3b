"""Data: the corpus model, its file format, importers and exporters."""
