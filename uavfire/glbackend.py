"""Which off-screen OpenGL backend MuJoCo should bind to, decided before ``mujoco`` loads.

MuJoCo's Python renderer binds its GL backend once, from ``MUJOCO_GL``, when ``mujoco``
is first imported, and the binding cannot be changed later in the same process (the
GL function loader stays tied to the first library).  So ``uavfire/__init__.py`` asks
``default_backend()`` before importing anything that imports ``mujoco``: EGL when its
library loads (hardware EGL on a GPU, Mesa's software EGL on a CPU), else OSMesa when
its library loads, else EGL, which then fails at the first render with a message that
names the missing package (``uavfire.render.ensure_gl_backend``).

This module must not import ``mujoco`` (nor anything that does).
"""

from __future__ import annotations

import ctypes

BACKENDS = ("egl", "osmesa")
GL_LIBRARIES: dict[str, tuple[str, ...]] = {
    "egl": ("libEGL.so.1", "libEGL.so"),
    "osmesa": ("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"),
}
"""Shared libraries whose loading means a backend may work."""
GL_PACKAGES: dict[str, str] = {
    "egl": "libegl1 and libegl-mesa0 (on a GPU, the NVIDIA driver's EGL instead of libegl-mesa0)",
    "osmesa": "libosmesa6",
}
"""The Debian / Ubuntu packages behind each backend."""
APT_PACKAGES: dict[str, str] = {"egl": "libegl1 libegl-mesa0", "osmesa": "libosmesa6"}


def library_missing(backend: str) -> str | None:
    """Why ``backend``'s shared library cannot be loaded, or None when it loads."""
    errors = []
    for name in GL_LIBRARIES[backend]:
        try:
            ctypes.CDLL(name)
            return None
        except OSError as error:
            errors.append(str(error))
    return "; ".join(errors)


def default_backend() -> str:
    """``egl`` if libEGL loads, else ``osmesa`` if libOSMesa loads, else ``egl``."""
    for backend in BACKENDS:
        if library_missing(backend) is None:
            return backend
    return "egl"
