#!/usr/bin/env python3
"""Converts the Astro Pi Mark II commissioning file into magcal's point CSV.

Input: tests/data/real/astropi_mk2/astropi_mk2_commissioning.csv (Sense HAT log: `Date/Time`
UTC, `Latitude`/`Longitude` in degrees, `Temperature` in °C, `MagX..MagZ` in microtesla).
Output (stdout): `time,lat_deg,lon_deg,alt_km,bx_nt,by_nt,bz_nt,temp_c`, times in RFC 3339 UTC,
the field in nT (1 µT = 1000 nT) and a constant altitude of 420 km (the file has no altitude
column; the ISS flew at 415–420 km, and 5 km of altitude move |R| by about 0.1 %).

Usage: python3 scripts/astropi_points.py > tests/data/real/astropi_mk2/astropi_mk2_points.csv
"""
import csv
import sys
from pathlib import Path

SOURCE = Path(__file__).resolve().parent.parent / "tests/data/real/astropi_mk2/astropi_mk2_commissioning.csv"
ALT_KM = 420.0


def main() -> None:
    out = sys.stdout
    out.write("time,lat_deg,lon_deg,alt_km,bx_nt,by_nt,bz_nt,temp_c\n")
    with SOURCE.open(newline="") as f:
        for row in csv.DictReader(f):
            time = row["Date/Time"].replace(" ", "T") + "Z"
            b = [round(float(row[c]) * 1000.0, 6) for c in ("MagX", "MagY", "MagZ")]
            out.write(
                f"{time},{row['Latitude']},{row['Longitude']},{ALT_KM:g},"
                f"{b[0]:g},{b[1]:g},{b[2]:g},{row['Temperature']}\n"
            )


if __name__ == "__main__":
    main()
