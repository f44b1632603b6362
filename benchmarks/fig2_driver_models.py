r"""The paper's Fig. 2 from the synthetic demonstration laps.

Left: the heteroscedastic GP driver model of each of the five (synthetic) styles, mean
and 2-sigma band of a lap's speed over ``s``. Right: the track layout. Writes the
bands as CSV first, then the figure.

Run: ``python benchmarks/fig2_driver_models.py [--track FILE] [--output DIR]``
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from planner import Track  # noqa: E402
from planner.drivers.demonstrations import STYLES, synthetic_laps  # noqa: E402
from planner.drivers.driver_model import DriverModel  # noqa: E402
from planner.ocp.plotting import track_map  # noqa: E402

OUTPUT = Path(__file__).resolve().parents[1] / "docs" / "figures"


def driver_model_bands(track: Track, seed: int = 0) -> pd.DataFrame:
    laps = synthetic_laps(track, seed=seed)
    s = np.linspace(0, track.length_m, 600, endpoint=False)
    rows = []
    for style in STYLES:
        mean, variance = DriverModel.fit(laps, styles=[style]).predict(s)
        rows.append(pd.DataFrame({"style": style, "s": s, "mean": mean, "std": np.sqrt(variance)}))
    return pd.concat(rows, ignore_index=True)


def plot(bands: pd.DataFrame, track: Track) -> plt.Figure:
    fig, (left, right) = plt.subplots(1, 2, figsize=(13, 4.2), gridspec_kw={"width_ratios": [2.2, 1]})
    for i, (style, band) in enumerate(bands.groupby("style", sort=False)):
        color = f"C{i}"
        left.plot(band.s, band["mean"] * 3.6, color=color, label=f"{style} ({STYLES[style].kind})")
        left.fill_between(
            band.s,
            (band["mean"] - 2 * band["std"]) * 3.6,
            (band["mean"] + 2 * band["std"]) * 3.6,
            color=color,
            alpha=0.25,
        )
    left.set_xlabel("path position s [m]")
    left.set_ylabel("speed [km/h]")
    left.set_title("Driver models (mean, 2-sigma) of SYNTHETIC demonstration laps")
    left.legend(fontsize="small", ncol=2)
    track_map(right, track)
    right.set_title(f"{track.name} ({track.length_m / 1000:.2f} km)")
    fig.tight_layout()
    return fig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--track", type=Path, default=None, help="centreline CSV (default: built-in course)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", type=Path, default=OUTPUT)
    args = parser.parse_args()
    warnings.filterwarnings("ignore", module="linear_operator")
    track = Track.handling_course() if args.track is None else Track.from_csv(args.track)
    bands = driver_model_bands(track, args.seed)
    args.output.mkdir(parents=True, exist_ok=True)
    bands.to_csv(args.output / "fig2_driver_models.csv", index=False)
    plot(bands, track).savefig(args.output / "fig2_driver_models.png", dpi=120)
    print(f"wrote {args.output / 'fig2_driver_models.png'} and .csv")


if __name__ == "__main__":
    main()
