"""Meshes and BOP data: generation, ground truth, training and evaluation.

    meshes     object meshes from the pybullet / robosuite wheels, PNG and BOP model writers
    synth      the synthetic BOP dataset generator (`synth-bop`, numpy rasteriser)
    gt_codes   BOP split reading and the ground-truth keypoint codes (`gt-codes`)
    train      training on a BOP split, resumable (`train`)
    evaluate   PyTorch + OpenCV pose metrics on a BOP split (`evaluate`)
"""
