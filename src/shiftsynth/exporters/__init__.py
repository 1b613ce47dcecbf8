"""Exporters: core types -> files (``generate_<fmt>`` pure, ``write_<fmt>`` atomic)."""
