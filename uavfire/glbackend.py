"""Which off-screen OpenGL backend MuJoCo should bind to, decided before ``mujoco`` loads.

MuJoCo's Python renderer binds its GL backend once, from ``MUJOCO_GL``, when ``mujoco``
is first imported, and the binding cannot be changed later in the same process (the
GL function loader stays tied to the first library).  So ``uavfire/__init__.py`` asks
``default_backend()`` before importing anything that imports ``mujoco``: EGL when its
library loads (hardware EGL on a GPU, Mesa's software EGL on a CPU), else OSMesa when
its library loads, else EGL, which then fails at the first render with a message that
names the missing package (:func:`ensure_gl_backend`, which the renderer calls: when the
bound backend fails, the others are tried in fresh interpreters).

A ``MUJOCO_GL`` set to ``egl`` or ``osmesa`` whose library does not load would make
``import mujoco`` itself fail deep inside PyOpenGL; ``select_backend`` says so first,
naming the package.

This module must not import ``mujoco`` at import time (nor anything that does).
"""

from __future__ import annotations

import ctypes
import os
import subprocess
import sys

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


class GLBackendError(RuntimeError):
    """No off-screen OpenGL backend works; the message names the missing system package."""


def library_missing(backend: str) -> str | None:
    """Why ``backend``'s shared library cannot be loaded, or None when it loads."""
    errors = []
    for name in GL_LIBRARIES[backend]:
        try:
            ctypes.CDLL(name)
            return None
        except OSError as error:
            errors.append(str(error))
    return errors[0]  # the preferred soname's error says enough


def default_backend() -> str:
    """``egl`` if libEGL loads, else ``osmesa`` if libOSMesa loads, else ``egl``."""
    for backend in BACKENDS:
        if library_missing(backend) is None:
            return backend
    return "egl"


def select_backend() -> str:
    """Set ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM``) for this process; returns the backend.

    Unset: ``default_backend()``.  Set to ``egl`` or ``osmesa`` with a library that does
    not load: ``GLBackendError`` naming the package (``import mujoco`` would fail anyway)."""
    requested = os.environ.get("MUJOCO_GL")
    if requested is None:
        os.environ["MUJOCO_GL"] = default_backend()
    else:
        backend = requested.lower().strip()
        missing = library_missing(backend) if backend in GL_LIBRARIES else None
        if missing is not None:
            works = [b for b in BACKENDS if b != backend and library_missing(b) is None]
            instead = f", or use MUJOCO_GL={works[0]}, whose library loads here" if works else ""
            raise GLBackendError(
                f"MUJOCO_GL={requested} but its library does not load ({missing}): install "
                f"{GL_PACKAGES[backend]} (Debian/Ubuntu: apt-get install {APT_PACKAGES[backend]}){instead}"
            )
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    return os.environ["MUJOCO_GL"]


# ------------------------------------------------------------ checking the bound backend
# These run after ``mujoco`` is imported (by the renderer), so they import it themselves.
_backend_checked: str | None = None


def bound_backend() -> str:
    """The GL backend MuJoCo's Python renderer bound to when ``mujoco`` was imported."""
    from mujoco.rendering.classic import gl_context

    return (getattr(gl_context, "_MUJOCO_GL", "") or "glfw").lower()


def _try_current_backend() -> str | None:
    """Render one 8 × 8 frame of an empty model with the backend MuJoCo is bound to.

    Returns None when it works, else the error."""
    import mujoco

    try:
        model = mujoco.MjModel.from_xml_string("<mujoco/>")
        with mujoco.Renderer(model, height=8, width=8) as renderer:
            renderer.update_scene(mujoco.MjData(model))
            renderer.render()
    except Exception as error:  # noqa: BLE001 - any failure means "this backend does not work"
        return f"{type(error).__name__}: {error}".strip()
    return None


def probe_backend(backend: str, timeout_s: float = 60.0) -> str | None:
    """Render one small frame with ``backend`` in a fresh interpreter (MuJoCo binds its
    backend at import, so only a new process can try another one).

    Returns None when it works, else the reason."""
    if backend in GL_LIBRARIES:
        missing = library_missing(backend)
        if missing is not None:
            return f"its library does not load: {missing}"
    code = (
        "import mujoco\n"
        "model = mujoco.MjModel.from_xml_string('<mujoco/>')\n"
        "with mujoco.Renderer(model, height=8, width=8) as renderer:\n"
        "    renderer.update_scene(mujoco.MjData(model))\n"
        "    renderer.render()\n"
    )
    env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
    try:
        result = subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=timeout_s
        )
    except subprocess.TimeoutExpired:
        return f"rendering a test frame took longer than {timeout_s:.0f} s"
    if result.returncode == 0:
        return None
    lines = [line for line in result.stderr.strip().splitlines() if line.strip()]
    return lines[-1] if lines else f"exit status {result.returncode}"


def backend_error_message(reasons: dict[str, str], working: str | None = None) -> str:
    """The message of ``GLBackendError``: what failed, the packages to install, what works."""
    parts = []
    packages = []
    for backend, reason in reasons.items():
        if backend in GL_PACKAGES:
            parts.append(f"{backend.upper()} failed ({reason}); it needs {GL_PACKAGES[backend]}")
            packages.append(APT_PACKAGES[backend])
        else:
            parts.append(
                f"MUJOCO_GL={backend} failed ({reason}; was mujoco imported before uavfire, "
                "with MUJOCO_GL unset?)"
            )
    if working is not None:
        return (
            f"off-screen rendering with {'; '.join(parts)}. {working.upper()} works here: "
            f"run with MUJOCO_GL={working} (set before Python starts)"
        )
    install = f" On Debian/Ubuntu: apt-get install {' '.join(packages)}." if packages else ""
    return (
        f"no off-screen OpenGL backend works: {'; '.join(parts)}.{install} Then choose one with "
        "MUJOCO_GL=egl or MUJOCO_GL=osmesa (set before Python starts)."
    )


def ensure_gl_backend() -> str:
    """Make sure off-screen rendering works in this process; returns the backend.

    ``uavfire`` picks the backend before ``mujoco`` loads (``uavfire.glbackend``: EGL,
    else OSMesa).  When the bound backend still fails (say libEGL loads but no EGL
    driver does), the others are tried in fresh interpreters and ``GLBackendError``
    says which system package is missing, or which ``MUJOCO_GL`` works instead.
    Checked once per process."""
    global _backend_checked
    if _backend_checked is not None:
        return _backend_checked
    backend = bound_backend()
    failure = _try_current_backend()
    if failure is None:
        _backend_checked = backend
        return backend
    missing = library_missing(backend) if backend in GL_LIBRARIES else None
    reasons = {backend: f"its library does not load: {missing}" if missing else failure}
    for other in BACKENDS:
        if other == backend:
            continue
        other_failure = probe_backend(other)
        if other_failure is None:
            raise GLBackendError(backend_error_message(reasons, working=other))
        reasons[other] = other_failure
    raise GLBackendError(backend_error_message(reasons))
