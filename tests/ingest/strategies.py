"""Hypothesis strategies for the ingest property tests."""

from __future__ import annotations

from hypothesis import strategies as st

from service.ingest import ReadOptions

MCAP_MAGIC = b"\x89MCAP0\r\n"

#: Text that looks like a delimited table often enough to reach the parsers.
table_text = st.lists(
    st.lists(
        st.one_of(
            st.floats(allow_nan=False, allow_infinity=False, width=32).map(lambda v: f"{v:g}"),
            st.integers(-5, 500).map(str),
            st.sampled_from(["", "nan", "inf", "x", "t", "time", "Frame", "X", "mm", '"a"']),
        ),
        min_size=1,
        max_size=6,
    ).map(lambda cells: ",".join(cells)),
    min_size=0,
    max_size=40,
).map(lambda lines: "\n".join(lines))

#: Headers of each lab format followed by arbitrary text.
lab_prefixes = st.sampled_from(
    [
        "Format Version,1.23,Export Frame Rate,100,Length Units,Millimeters\n\n",
        "Trajectories\n100\n,,a:b,,\nFrame,Sub Frame,X,Y,Z\n,,mm,mm,mm\n",
        "NO_OF_FRAMES\t3\nFREQUENCY\t100\nMARKER_NAMES\ta\tb\n",
        "PathFileType\t4\t(X/Y/Z)\tf.trc\nDataRate\tUnits\n100\tmm\nFrame#\tTime\tA\n\t\tX1\tY1\tZ1\n",
    ]
)

options = st.builds(
    ReadOptions,
    topic=st.one_of(st.none(), st.text(max_size=8)),
    body=st.one_of(st.none(), st.text(max_size=8)),
    rate=st.one_of(st.none(), st.floats(min_value=-10, max_value=1e4)),
    time_range=st.one_of(st.none(), st.tuples(st.floats(-1, 10), st.floats(-1, 10))),
    max_gap=st.floats(min_value=-1, max_value=10),
    split=st.booleans(),
)
