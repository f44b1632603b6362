import numpy as np
import pandas as pd
import pytest

from planner.laps import LapDataError, load_laps, resample_laps


def laps_table():
    s = np.linspace(0, 90, 10)
    return pd.concat([pd.DataFrame({"lap": i, "style": "x", "s": s + i, "v": 10 + s / 10}) for i in range(2)])


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_load_and_resample(tmp_path, suffix):
    path = tmp_path / f"laps{suffix}"
    table = laps_table()
    table.to_csv(path, index=False) if suffix == ".csv" else table.to_parquet(path)
    laps = load_laps(path, s_grid=np.arange(0, 100, 5.0), length_m=100.0)
    assert laps.groupby("lap").size().tolist() == [20, 20]
    assert laps.attrs["length_m"] == 100.0
    assert laps.v.between(10, 19).all()


def test_errors(tmp_path):
    with pytest.raises(LapDataError, match="not found"):
        load_laps(tmp_path / "missing.csv")
    (tmp_path / "laps.txt").write_text("x")
    with pytest.raises(LapDataError, match="csv or .parquet"):
        load_laps(tmp_path / "laps.txt")
    mixed = laps_table()
    mixed.loc[mixed.index[0], "style"] = "y"
    mixed.to_csv(tmp_path / "mixed.csv", index=False)
    with pytest.raises(LapDataError, match="mixes styles"):
        load_laps(tmp_path / "mixed.csv")


def test_open_resampling_holds_ends():
    laps = resample_laps(laps_table(), np.array([-5.0, 200.0]))
    assert laps.v.tolist() == [10.0, 19.0, 10.0, 19.0]
