"""The child process that renders one replay GIF for the dashboard (``campaign.dashboard.replays``).

``python -m campaign.dashboard.render --campaign-id ID --trial ID --out FILE.gif`` with the store in
``CAMPAIGN_STORE``: replays the trial (``campaign.replay.record``), writes the GIF and prints one JSON line,
``{"frames", "verdict", "message"}`` or ``{"error"}`` (exit code 2). The store is opened read-only
(``create=False``); nothing is written to it.
"""

from __future__ import annotations

import argparse
import json
import sys

from campaign.errors import CampaignError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m campaign.dashboard.render")
    parser.add_argument("--campaign-id", type=int, required=True)
    parser.add_argument("--trial", type=int, required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--fps", type=float, default=10.0)
    args = parser.parse_args(argv)
    try:
        answer = render(args.campaign_id, args.trial, args.out, args.width, args.height, args.fps)
    except CampaignError as exc:
        print(json.dumps({"error": str(exc)[:500]}))
        return 2
    print(json.dumps(answer))
    return 0


def render(
    campaign_id: int, trial_id: int, out: str, width: int, height: int, fps: float
) -> dict[str, object]:
    from campaign import replay as rp
    from campaign.store import repository as repo
    from campaign.store.engine import open_store

    store = open_store(None, create=False)
    try:
        info = repo.get_campaign_by_id(store, campaign_id)
        trials = rp.trials_of(store, info, trial_id=trial_id)
        spec = rp.campaign_spec(info)
        check = rp.model_check(info, spec)
        result, clip = rp.record(spec, trials[0], out, fps=fps, width=width, height=height)
    finally:
        store.dispose()
    if check.changed:
        verdict = "model-changed"
        message = (
            f"Not compared: {check.message()}. The GIF shows the same parameters under the current model."
        )
    elif result.exact:
        verdict, message = "exact", "The replay reproduces the stored outcome bit for bit."
    else:
        verdict = "differs"
        message = "The replay DIFFERS from the stored outcome: " + "; ".join(
            d.describe() for d in result.differences
        )
    return {"frames": clip.frames, "verdict": verdict, "message": message[:2000]}


if __name__ == "__main__":
    sys.exit(main())
