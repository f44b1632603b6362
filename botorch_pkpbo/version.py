r"""The library version (its own module, so submodules can import it without cycles)."""

__version__ = "0.2.0"
