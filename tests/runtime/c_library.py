"""Compile an exported controller (``flexreshape.runtime.export_c``) and load it with ctypes."""

import ctypes
import shutil
import subprocess
from pathlib import Path

CC = shutil.which("gcc") or shutil.which("cc")
# no value-changing optimisation: the C step must equal the Python step to rounding
CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off"]


def load_controller_library(src, prefix: str, out_dir=None) -> ctypes.CDLL:
    """Build ``src`` as a shared library and declare ``<prefix>_step/_reset/_state_size``."""
    src = Path(src)
    lib = Path(out_dir or src.parent) / f"lib{prefix}.so"
    subprocess.run([CC, *CFLAGS, "-fPIC", "-shared", "-o", str(lib), str(src), "-lm"], check=True)
    so = ctypes.CDLL(str(lib))
    getattr(so, f"{prefix}_state_size").restype = ctypes.c_size_t
    step = getattr(so, f"{prefix}_step")
    step.restype = ctypes.c_int
    step.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_double), ctypes.c_double,
                     ctypes.POINTER(ctypes.c_double)]
    getattr(so, f"{prefix}_reset").argtypes = [ctypes.c_void_p]
    return so


def new_state(so, prefix: str):
    """A reset controller state buffer of the library's own size."""
    state = ctypes.create_string_buffer(getattr(so, f"{prefix}_state_size")())
    getattr(so, f"{prefix}_reset")(state)
    return state
