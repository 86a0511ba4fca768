"""Converters from real robot recordings (``/work/shared/realdata``) to diagnosis datasets."""
