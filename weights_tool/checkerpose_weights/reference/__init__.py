"""The PyTorch reference of the CheckerPose network and what is built on it.

    network      the reference network (PoseNet_GNNskip, the official layout and state_dict keys)
    ckpw_model   a `.ckpw` file as a reference network (the inverse of BN folding)
    golden       reference outputs of the network (`golden`) and their comparison (`compare`)
    synthetic    seeded official-format checkpoints and FPS keypoint pickles for tests
                 (`make-checkpoint`, `make-keypoints`)
"""
