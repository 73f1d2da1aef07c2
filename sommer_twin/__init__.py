"""sommer_twin: a ROS 2 digital twin of non-ideally driven rotors (Sommerfeld effect).

The sub-packages are the architecture, bottom to top (the README's layout table;
``tests/test_layers.py`` keeps every import pointing down): ``physics``, ``simulation``,
``cosim``, ``interface`` (the ROS interface written down, without ROS), ``analyses``,
``sweep``, ``supervision``, ``reproduce`` (no ROS), then ``ros``, ``recording``,
``calibration`` (no ROS), ``viz``, ``nodes``, ``tools`` and ``cli``.
"""
__version__ = "0.1.0"


def lazy_exports(package: str, exports: dict):
    """Names of a package loaded from its submodules on first use (PEP 562).

    ``exports`` maps submodule name -> names it provides.  Returns ``(module_of,
    __getattr__, __dir__)`` for the package to bind at module level, so that importing
    the package does not import what its submodules need (scipy, Dask, pyarrow) until a
    name is used; a loaded name is cached in the package's namespace.
    """
    import importlib
    import sys

    module_of = {name: module for module, names in exports.items() for name in names}

    def __getattr__(name):
        module = module_of.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f".{module}", package), name)
        vars(sys.modules[package])[name] = value
        return value

    def __dir__():
        return sorted(set(vars(sys.modules[package])) | set(module_of))

    return module_of, __getattr__, __dir__
