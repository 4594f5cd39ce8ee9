"""Official CheckerPose checkpoint + keypoints -> `.ckpw` (`python -m checkerpose_weights convert`).

    checkpoint    safe loading of official checkpoints (torch.load weights_only, minimal allow-list)
    safe_pickle   the restricted unpickler of the official FPS keypoint pickles
    ply           the PLY reader (object meshes: vertices, faces)
    fps           farthest point sampling, the official rule; the official FPS pickle writer
    fold_bn       BatchNorm folding into the preceding conv
    visibility    Hidden Point Removal visibility and the self-occlusion measure r_so (qhull)
    converter     the conversion itself and its command line

`ConvertError` (here) is the one-line error of a conversion that cannot proceed.
"""


class ConvertError(Exception):
    """A conversion that cannot proceed; the message is one line naming the problem."""
