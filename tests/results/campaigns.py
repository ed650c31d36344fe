"""Small campaigns for the results tests, run through the real coordinator loop, and an image check.

Every campaign runs with the inline executor on a SQLite file: the analytic ones in milliseconds, the
robot ones with time limits short enough that a trial takes well under a second.
"""

from __future__ import annotations

from pathlib import Path

from campaign import spec as spec_module
from campaign.executors.inline import InlineExecutor
from campaign.loop import CampaignRunner
from campaign.store import repository as repo
from campaign.store.engine import open_store

ES_SPHERE = """
[campaign]
name = "es_sphere"
seed = 5
[task]
name = "bench.sphere"
dimensions = 3
noise = 0.01
[strategy]
kind = "es"
population = 6
parents = 2
[evaluation]
repeats = 2
[stop]
generations = 5
[execution]
executor = "inline"
"""

GRID_SPHERE = """
[campaign]
name = "grid_sphere"
seed = 3
[task]
name = "bench.sphere"
dimensions = 3
[strategy]
kind = "grid"
batch = 10
values = { x0 = [-2.0, -1.0, 0.0, 1.0, 2.0], x1 = { low = -1.5, high = 1.5, count = 4 }, x2 = [0.0, 0.5] }
[execution]
executor = "inline"
"""

#: One small campaign per registered task: replaying one of its trials must give the stored outcome.
TASK_CAMPAIGNS = {
    "bench.sphere": ES_SPHERE,
    "bench.rosenbrock": """
[campaign]
name = "rosenbrock"
seed = 2
[task]
name = "bench.rosenbrock"
noise = 0.1
[strategy]
kind = "es"
population = 4
recombination = "discrete"
[stop]
generations = 2
""",
    "bench.rastrigin": """
[campaign]
name = "rastrigin"
seed = 9
[task]
name = "bench.rastrigin"
dimensions = 2
diverge_probability = 0.3
[strategy]
kind = "es"
population = 4
[stop]
generations = 1
""",
    "nao.beacon_walk": """
[campaign]
name = "nao_tiny"
seed = 4
[task]
name = "nao.beacon_walk"
time_limit_s = 1.0
[strategy]
kind = "es"
population = 2
[start]
kind = "around"
spread = 0.02
include_center = true
[evaluation]
repeats = 2
[stop]
generations = 1
""",
    "cheetah.run": """
[campaign]
name = "cheetah_tiny"
seed = 1
[task]
name = "cheetah.run"
settle_s = 0.2
actuate_s = 0.6
[strategy]
kind = "grid"
values = { amplitude = [1.0, 1.7] }
""",
}


def build(url: str, text: str) -> repo.CampaignInfo:
    """Run the campaign in ``text`` to its end in this process and return its stored row."""
    store = open_store(url)
    try:
        return CampaignRunner(store, spec_module.loads(text, "test.toml"), InlineExecutor()).run().campaign
    finally:
        store.dispose()


def assert_rich_png(path: Path, min_colors: int = 30) -> None:
    """A valid PNG with real content: a few hundred pixels across, many colours, not a flat image."""
    import numpy as np
    from PIL import Image

    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    with Image.open(path) as image:
        image.verify()
    with Image.open(path) as image:
        pixels = np.asarray(image.convert("RGB"))
    assert pixels.shape[0] >= 200 and pixels.shape[1] >= 300, pixels.shape
    colours = np.unique(pixels.reshape(-1, 3), axis=0)
    assert len(colours) >= min_colors, f"{path}: only {len(colours)} colours"
    assert pixels.std() > 10, f"{path}: nearly flat image"
