"""checkerpose-weights: the offline Python side of checkerpose, a C11 + OpenCL library for 6-DoF
object pose by the CheckerPose method.

It makes and checks the `.ckpw` weight file the C library loads, and holds the PyTorch and data
tooling around it, in four subpackages by concern:

    format/     the `.ckpw` file: constants (FORMAT.md), CRC-32C, tensor schema, reader, writer
    convert/    official PyTorch checkpoint + keypoints -> `.ckpw`: safe checkpoint and pickle
                loading, BatchNorm folding, PLY reading, farthest point sampling, the
                self-occlusion measure (Hidden Point Removal visibility, r_so)
    reference/  the PyTorch reference network, `.ckpw` -> network, golden outputs, synthetic
                official-format checkpoints and keypoints for tests
    data/       meshes, the synthetic BOP data generator, ground-truth codes, training and
                evaluation on BOP splits

`python -m checkerpose_weights COMMAND` (`__main__.py`) is the command line of all of them.
Importing this package imports nothing heavy (no numpy, no torch), so the CLI starts quickly; the
modules that need numpy or torch import them themselves. The FORMAT constants (`MAGIC`,
`DTYPE_F32`, ...) live in `checkerpose_weights.format` and are also importable from here.
"""

__version__ = "0.1.0"

from .format import *  # noqa: E402,F401,F403  the FORMAT constants (no numpy)
