"""racer_train: the training half of racer (the `racer-deepracer-train` wheel).

Its native module links libtorch and takes it from the `torch` package of this Python
environment, the way torchvision does: `import torch` loads libtorch into the process, and
the module's libraries resolve to it. So the torch must be the exact version racer was built
against; `load()` checks that first and says what to install otherwise, rather than leaving
the user a loader error.

Users do not import this package: `racer.Trainer`, `racer.Policy` and the `racer` command
load it on first use.
"""

from __future__ import annotations

#: The libtorch version the native module was built against (tch 0.26 binds 2.13.0;
#: scripts/setup-libtorch.sh installs the same; a test checks that they agree).
TORCH_VERSION = "2.13.0"

#: What to run when torch is missing or of another version.
INSTALL_HINT = (
    f'pip install "torch=={TORCH_VERSION}"   '
    f"(CPU only, smaller: pip install torch=={TORCH_VERSION} --index-url https://download.pytorch.org/whl/cpu)"
)

_native = None


def load():
    """The native module (`racer_train._racer_train`), after checking this environment's torch."""
    global _native
    if _native is not None:
        return _native
    try:
        import torch
    except ImportError as e:
        raise ImportError(
            f"racer's training (racer.Trainer, racer.Policy, the racer command) needs PyTorch {TORCH_VERSION} "
            f"in this Python environment, and importing torch failed ({e}). Install it with:\n    {INSTALL_HINT}"
        ) from e
    found = torch.__version__.split("+")[0]
    if found != TORCH_VERSION:
        raise ImportError(
            f"racer's training was built against PyTorch {TORCH_VERSION}, but this environment has "
            f"torch {torch.__version__} ({torch.__file__}); libtorch's C++ ABI changes between versions. "
            f"Install the matching one with:\n    {INSTALL_HINT}"
        )
    from racer_train import _racer_train

    _native = _racer_train
    return _native
