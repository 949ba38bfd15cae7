"""A fuzz of the CLI (hypothesis, derandomized so that CI is reproducible): ``main(argv)``
called in-process with generated argument lists and generated file contents always ends
with exit status 0 or 2, a refusal one line on stderr, never a traceback; and
``identify`` on generated logs either fits or raises pneumri's own error types."""

from __future__ import annotations

import contextlib
import io
import warnings

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from test_fuzz_api import _fuzz  # the suite's one fuzz setting (derandomized)

import pneumri
from pneumri.cli import main

NUMBERS = st.sampled_from(["0", "-1", "nan", "inf", "1e400", "x", "", "0.5", "1", "2.5e5"])
SMALL_TIMES = st.sampled_from(["0.05", "0.2", "0", "-1", "nan", "x", "1e9"])
PERIODS = st.sampled_from(["0.001", "0.002", "0", "-1", "nan", "x", "0.5"])
NAME_VALUE = st.builds(
    lambda k, v: f"{k}={v}",
    st.sampled_from(["b", "L_l", "F_f", "m", "nope", "", "kp", "n_segments", "seed"]),
    NUMBERS,
)
LINE = st.lists(
    st.sampled_from(["0.001", "5.0", "0.01", "3e5", "nan", "", "x", "1e400", "-7", "é"]),
    min_size=0,
    max_size=6,
).map(",".join)
HEADERS = st.sampled_from(["t,u,x,p_v", "t,u,x", "t;u;x;p_v", "", "#c", "t,u,x,p_v,p_v"])
CONTENTS = st.one_of(
    st.builds(lambda h, rows: "\n".join([h, *rows]), HEADERS, st.lists(LINE, max_size=8)),
    st.binary(max_size=64).map(lambda b: b.decode("latin-1")),
    st.sampled_from(['{"b": 3}', '{"b": "x"}', "[1, 2]", '{"m": 1e400}', "{", ""]),
)


def _options(tmp):
    files = st.sampled_from(
        [str(tmp / "in.csv"), str(tmp / "in.json"), str(tmp / "none.csv"), str(tmp)]
    )
    outs = st.sampled_from(
        [str(tmp / "o.csv"), str(tmp / "o.json"), str(tmp / "o.xyz"), str(tmp / "no" / "o.csv")]
    )
    simulate = st.lists(
        st.one_of(
            st.tuples(st.sampled_from(["--param", "--model", "--gains", "--hifi"]), NAME_VALUE),
            st.tuples(st.just("--duration"), SMALL_TIMES),
            st.tuples(st.just("--dt"), PERIODS),
            st.tuples(st.just("--controller"), st.sampled_from(["dsc", "line-preview", "x"])),
            st.tuples(st.just("--plant"), st.sampled_from(["lumped", "x"])),
            st.tuples(st.just("--params"), files),
            st.tuples(st.just("--out"), outs),
            st.tuples(st.just("--faults"), st.sampled_from(["dropout=1,1.1", "x=1", "dropout=a"])),
            st.tuples(st.just("--observer-init"), NUMBERS),
            st.tuples(st.just("--bogus"), NUMBERS),
        ),
        max_size=4,
    )
    identify = st.lists(
        st.one_of(
            st.tuples(st.just("--fields"), st.sampled_from(["b", "b,F_f", "nope", ""])),
            st.tuples(st.just("--params"), files),
            st.tuples(st.just("--param"), NAME_VALUE),
            st.tuples(st.just("--window"), NUMBERS),
            st.tuples(st.just("--workers"), st.sampled_from(["1", "0", "-1", "x"])),
            st.tuples(st.just("--plot"), outs),
            st.tuples(st.just("--out"), outs),
        ),
        max_size=3,
    )
    excitation = st.lists(
        st.one_of(
            st.tuples(st.just("--duration"), SMALL_TIMES),
            st.tuples(st.just("--dt"), PERIODS),
            st.tuples(st.just("--seed"), NUMBERS),
            st.tuples(st.just("--amplitude"), NUMBERS),
            st.tuples(st.just("--out"), outs),
        ),
        max_size=3,
    )
    return st.one_of(
        st.tuples(st.just("simulate"), st.sampled_from(["sine", "x", ""]), simulate),
        st.tuples(st.just("identify"), files, identify),
        st.tuples(
            st.just("excitation"), st.sampled_from(["steps", "closed-loop", "x"]), excitation
        ),
    )


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with (
        contextlib.redirect_stdout(out),
        contextlib.redirect_stderr(err),
        warnings.catch_warnings(),
    ):
        warnings.simplefilter("ignore")
        try:
            code = main(argv)
        except SystemExit as exc:
            code = exc.code
    return code, err.getvalue()


def test_cli_exits_0_or_2_with_one_line(tmp_path):
    @_fuzz(80)
    @given(data=st.data())
    def check(data):
        (tmp_path / "in.csv").write_text(data.draw(CONTENTS), encoding="latin-1")
        (tmp_path / "in.json").write_text(data.draw(CONTENTS), encoding="latin-1")
        command, positional, options = data.draw(_options(tmp_path))
        argv = [command, positional, *(w for pair in options for w in pair)]
        code, err = _run(argv)
        assert code in (0, 2, None), (argv, code, err)
        if code == 2:
            lines = [line for line in err.splitlines() if line.strip()]
            assert len(lines) == 1, (argv, err)
            assert "Traceback" not in err

    check()


def _log(n, rows):
    t = np.arange(n) * 1e-3
    return {"t": t, **rows}


LOG_VALUES = st.one_of(
    st.floats(-1e6, 1e6),
    st.sampled_from([0.0, 5.0, 3e5, 1e-3, np.nan, np.inf]),
)


@pytest.mark.filterwarnings("ignore")
@_fuzz(30)
@given(
    n=st.integers(0, 40),
    cols=st.lists(st.sampled_from(["u", "x", "p_v", "p_a", "junk"]), unique=True, max_size=5),
    fill=LOG_VALUES,
    noise=st.floats(0, 1e5),
)
def test_identify_on_fuzzed_logs_fits_or_refuses_in_pneumris_terms(n, cols, fill, noise):
    rng = np.random.default_rng(n)
    log = _log(n, {c: fill + noise * rng.standard_normal(n) for c in cols})
    try:
        pneumri.identify(log, fields=["b"], workers=1)
    except (pneumri.ParameterError, pneumri.SimulationError):
        pass
