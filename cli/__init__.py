"""The ``seamcraft`` command line: thin click commands over the :mod:`seamcrafter` library.

Installed as ``seamcrafter.cli`` (this folder is mapped there by pyproject.toml).
"""
