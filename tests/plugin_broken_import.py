"""A plug-in module that fails while it is imported."""
raise ImportError("this module needs a package that is not installed")
