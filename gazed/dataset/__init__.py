"""Head-motion datasets from your own recordings: GoPro import and inspection.

Workflow (the paper's "Head motion data collection", for another person,
culture of gaze or robot):

1. Record: a GoPro HERO8 or later (or MAX) on a head strap, lens forward near
   the eyes, 30 fps; these cameras record CORI, the camera's fused
   orientation (older ones only GYRO, integrated here instead). Rest a moment
   on each point before moving (the paper's end rule needs 20 frames,
   0.67 s, of near stillness). Press the HiLight button to mark trials: the
   stream between two tags is one trial, nothing before the first tag counts.
2. `gazed dataset import GX010001.MP4 --out mine.npz`
3. `gazed dataset show mine.npz --out figs/` (counts, lengths, coverage, flags)
4. `gazed train motion --data mine.npz [--data more.npz] --out models/mine`
5. `gazed eval motion --data mine.npz --data trajectories.npz --out cmp/`: each
   dataset with the model trained on it (found under models/ by the sha256 in
   its training.json, else trained now into cmp/models/<name>), each model
   against its own data, all on the same figures (cmp/compare_models.png).

Modules: `gpmf` reads the telemetry with GoPro's parser, `mp4` the boxes
around it, `orientation` turns camera orientation into head (yaw, pitch) in
the robot's convention, `importer` cuts it into trajectories in the shipped
layout, `summary` checks and plots a dataset.
"""
