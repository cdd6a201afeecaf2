"""A Parquet file read back with the stock pyarrow equals the CSV beside it.

Usage: check_parquet.py FILE.parquet FILE.csv

Same columns in the same order, same number of rows, and every value the
same double (or integer) as the CSV's text reads to; NaN equals NaN. Prints
one line: the rows and columns compared, and the Arrow type of each kind.
"""

import csv
import math
import sys

import pyarrow.parquet as pq


def main() -> int:
    parquet_path, csv_path = sys.argv[1], sys.argv[2]
    table = pq.read_table(parquet_path)
    with open(csv_path, newline="") as f:
        rows = list(csv.reader(f))
    header, rows = rows[0], rows[1:]
    if table.column_names != header:
        print(f"columns differ:\n parquet {table.column_names}\n csv     {header}")
        return 1
    if table.num_rows != len(rows):
        print(f"rows differ: parquet {table.num_rows}, csv {len(rows)}")
        return 1
    for c, name in enumerate(header):
        column = table.column(name).to_pylist()
        for r, (got, text) in enumerate(zip(column, rows)):
            want = text[c]
            if isinstance(got, float):
                same = (math.isnan(got) and want.lower() == "nan") or got == float(want)
            else:
                same = got == int(want)
            if not same:
                print(f"{name} row {r}: parquet {got!r}, csv {want!r}")
                return 1
    kinds = sorted({str(t) for t in table.schema.types})
    print(f"ok {table.num_rows} rows x {len(header)} columns ({', '.join(kinds)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
