"""pytest's importlib mode registers the source folder ``wmm_drivers/`` as a namespace package named
``wmm_drivers`` (parent of ``wmm_drivers.test``); swap in the real package (the colcon install)."""
import importlib
import sys

_mod = sys.modules.get('wmm_drivers')
if _mod is not None and getattr(_mod, '__file__', None) is None:
    del sys.modules['wmm_drivers']
importlib.import_module('wmm_drivers')
