"""Reading a store: the per-run table (pandas), the records as an xarray Dataset, the provenance.

    python examples/read_store.py out/shape_stats/sweep.h5     # a sweep store (or a run store)

``to_dataframe`` has one row per run (point, sweep axes, run, status, class, features);
``open_xarray`` the records with their dimensions (point, run, tau, component, ...) and units.
"""
import argparse
import json

import h5py

from warp_filament import open_xarray, to_dataframe


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("store", help="a run or sweep store (HDF5)")
    a = p.parse_args()
    df = to_dataframe(a.store)
    keys = [c for c in ("bu", "a", "c", "gamma", "t_final") if c in df.columns]
    print(df.head())
    if keys:                                         # class counts per sweep point
        print(df.groupby(keys, observed=False)["class"].value_counts().unstack())
    else:
        print(df["class"].value_counts())
    ds = open_xarray(a.store)
    print(ds["q"].dims, ds["q"].attrs.get("units"))
    final = ds["nodes"].isel(tau=-1)                 # final shapes, node positions (L)
    print("final end-to-end x distance (L):", float((final.isel(node=-1) - final.isel(node=0)).sel(
        node_component="x").mean()))
    with h5py.File(a.store) as f:
        prov = {k: f.attrs[k] for k in ("warp_filament_version", "git_commit", "created_utc", "device_name")
                if k in f.attrs}
    print(json.dumps({k: str(v) for k, v in prov.items()}, indent=1))


if __name__ == "__main__":
    main()
