"""Measurements: the benchmark and evaluation runs behind the README's numbers.

Kept apart from the stages they measure so that `gazed/` reads like the system
diagram; each module runs as `python -m gazed.bench.<name>` or behind a
`gazed bench ...` command, and imports its stage, never the other way round.

- `asd_model`: the Light-ASD graphs against the eager PyTorch model (`gazed bench asd`);
- `asd_pipeline`: whole real-time ticks of the perception stack (`gazed bench asd`);
- `face_recall`: face-detector options against small faces;
- `crop_eval`: the causal crop smoother against the offline one;
- `silence_eval`: decision scores of speech, silence and frozen faces;
- `robot`: trajectory playback over qi against the fake Nao (`gazed bench robot`).
"""
