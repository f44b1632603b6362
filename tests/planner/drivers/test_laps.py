import numpy as np
import pandas as pd
import pytest

from planner.drivers.laps import LapDataError, load_laps, resample_laps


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


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda t: t.assign(s=t.s / 1000), "covers"),  # s in km
        (lambda t: t.assign(s=t.s * 3), "track is"),  # s up to 3x the track
        (lambda t: t.assign(s=t.s - 50), "track is"),  # negative s
        (lambda t: t[t.s < 45], "covers|at least"),  # half a lap
        (lambda t: t.groupby("lap").head(2), "at least 10"),  # a 2-row lap
        (lambda t: t.assign(v=t.v * 1e6), "m/s"),  # speeds x 1e6
        (lambda t: t.iloc[:0], "no rows"),  # header only
        (lambda t: t.assign(lap=np.where(t.s > 80, np.nan, t.lap)), "without a lap id"),
    ],
)
def test_implausible_laps_are_refused(tmp_path, change, match):
    path = tmp_path / "laps.csv"
    change(laps_table()).to_csv(path, index=False)
    with pytest.raises(LapDataError, match=match):
        load_laps(path, length_m=100.0)


def test_bad_rows_are_named_by_plain_numbers(tmp_path):
    table = laps_table()
    table.iloc[6, table.columns.get_loc("v")] = np.nan
    table.to_csv(tmp_path / "laps.csv", index=False)
    with pytest.raises(LapDataError, match=r"row\(s\) \[6\]\.") as error:
        load_laps(tmp_path / "laps.csv", length_m=100.0)
    assert "np." not in str(error.value)
