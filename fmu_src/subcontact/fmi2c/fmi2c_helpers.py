# Helpers of the C FMI layer (fmi2c.h), run once per process per library copy in a private namespace:
# tracebacks as text, site-packages for a native host, slave creation under one process-wide lock, log
# queue draining and FMU state bytes. Not a module of the package: fmi2c/__init__.py compiles this file
# into the library as a C string (fmi2c_helpers.h), which fmi2c_python.c runs with PyRun_String.
import importlib as _importlib
import os as _os
import sys as _sys
import traceback as _traceback


def describe(t, v, tb):
    try:
        return ''.join(_traceback.format_exception(t, v, tb)).rstrip()
    except BaseException:
        return repr(v)
def setup_paths(exe, site_dirs):
    import site
    if exe and not _sys.executable:
        _sys.executable = exe
    for p in site_dirs.split(_os.pathsep):
        if p and _os.path.isdir(p) and p not in _sys.path:
            site.addsitedir(p)
def _kind(var):
    for c in type(var).__mro__:
        k = {'Real': 'R', 'Integer': 'I', 'Boolean': 'B', 'String': 'S'}.get(c.__name__)
        if k:
            return k
    return '?'
def _find_class(mod, name):
    cls = getattr(mod, name, None) if name else None
    if isinstance(cls, type):
        return cls
    import inspect
    found = [c for _, c in inspect.getmembers(mod, inspect.isclass)
             if any(b.__name__ == 'Fmi2Slave' for b in c.__mro__[1:]) and not inspect.isabstract(c)]
    if not found:
        raise LookupError(f'module {mod.__name__} defines no Fmi2Slave subclass named {name!r}')
    return max(found, key=lambda c: len(c.__mro__))
def _capi(cls):
    # the C functions of the class that defines them, unless a subclass overrides what they stand for
    for base in cls.__mro__:
        capi = base.__dict__.get('_fmi2c_capi')
        if isinstance(capi, dict):
            same = all(getattr(cls, m, None) is getattr(base, m, None)
                       for m in base.__dict__.get('_fmi2c_methods', ()))
            return capi if same else {}
    return {}
def _shared_lock():
    # one lock for every copy of this library in the process (each FMU has its own copy and helpers):
    # creating a slave puts the FMU's resources on sys.path for its imports, which must not interleave
    import threading
    import types
    m = types.ModuleType('_subcontact_fmi2c_shared', 'shared by the subcontact FMI layers of this process')
    m.create_lock = threading.RLock()
    return _sys.modules.setdefault(m.__name__, m).create_lock
_CREATE_LOCK = _shared_lock()
def create(resources, module, name, instance_name, visible):
    res = _os.path.realpath(resources)
    with _CREATE_LOCK:
        added = res not in [_os.path.realpath(p) for p in _sys.path if p]
        if added:
            _sys.path.insert(0, res)
        try:
            cls = _find_class(_importlib.import_module(module), name)
            slave = cls(instance_name=instance_name, resources=res, visible=bool(visible))
        finally:
            if added:
                try:
                    _sys.path.remove(res)
                except ValueError:
                    pass
    n = max(slave.vars, default=-1) + 1
    kinds = bytearray(b'\0' * n)
    for vr, var in slave.vars.items():
        kinds[vr] = ord(_kind(var))
    return slave, bytes(kinds), slave.log_queue, _capi(type(slave))
NONE = None
def drain(queue):
    out = [(int(m.status), str(m.category or ''), str(m.msg)) for m in queue]
    del queue[:len(out)]
    return out
def state_bytes(slave, state):
    b = slave._fmu_state_to_bytes(state)
    if not isinstance(b, (bytes, bytearray)):
        raise TypeError(f'_fmu_state_to_bytes returned {type(b).__name__}, not bytes')
    return bytes(b)
def state_from_bytes(slave, data):
    state = slave._fmu_state_from_bytes(data)
    check = getattr(slave, '_check_fmu_state', None)
    if check is not None:
        check(state)
    return state
