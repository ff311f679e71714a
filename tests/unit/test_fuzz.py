"""Property-based fuzzing of every parser that reads what an operator or a peer hands us: any input gives a
result or the project's own one-line error (:class:`~rlt_common.errors.RltError`), never another exception.

Targets: the AT2 reader, the case loader (and the validation of a run from it), ``--set`` parsing, the
controller-protocol decoder, the bag metadata reader, and the mcap reader (whose intact messages must be
originals). ``RLT_FUZZ_EXAMPLES`` sets the examples per target (2000 in the test suite; ``bench/fuzz.py``
runs more).
"""

import os
import tempfile
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rlt_common.errors import RltError

pytestmark = pytest.mark.slow  # 2000 examples per target: about a minute in all
EXAMPLES = int(os.environ.get('RLT_FUZZ_EXAMPLES', '2000'))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, database=None, print_blob=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large])
SRC = Path(__file__).resolve().parents[2] / 'ros2_ws' / 'src'
CASE = SRC / 'rlt_bringup' / 'cases' / 'paper-simulation.yaml'
TMP = Path(tempfile.mkdtemp(prefix='rlt-fuzz-'))

# YAML-ish values: scalars of every kind YAML produces, nested in lists and mappings.
scalars = st.one_of(st.none(), st.booleans(), st.integers(min_value=-2**70, max_value=2**70),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=20))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.one_of(st.text(max_size=12), st.integers()),
                                                                       inner, max_size=4)), max_leaves=12)
tokens = st.one_of(st.sampled_from(['NPTS=', 'DT=', 'SEC', ',', '.', '-', '+', 'e', 'E', 'nan', 'inf', '1_0', '\t',
                                    ' ', '\n', '0', '.01', '1e-3', '5372', 'G', 'UNITS OF G', 'CM/S2']),
                   st.text(alphabet='0123456789.-+eE ,=', max_size=8))


def _own_error_or_result(fn, *args, **kwargs):
    try:
        return fn(*args, **kwargs)
    except RltError as exc:
        text = str(exc)
        assert text and '\n' not in text, repr(text)  # one line
        return None


def _file(name: str, data: bytes) -> Path:
    p = TMP / name
    p.write_bytes(data)
    return p


# -- the AT2 reader ---------------------------------------------------------------------------------------
@FUZZ
@given(st.binary(max_size=400))
def test_at2_reader_on_any_bytes(data):
    from rlt_numerical.ground_motion import read_at2
    gm = _own_error_or_result(read_at2, _file('f.AT2', data))
    assert gm is None or (len(gm.acceleration) >= 2 and np.all(np.isfinite(gm.acceleration)) and gm.dt > 0)


@FUZZ
@given(st.lists(tokens, max_size=12), st.lists(st.one_of(tokens, st.floats().map(repr)), max_size=30))
def test_at2_reader_on_header_like_text(header, body):
    from rlt_numerical.ground_motion import load_ground_motion
    text = 'PEER\nEVENT\nACCELERATION TIME SERIES IN UNITS OF G\n' + ''.join(header) + '\n' + ' '.join(body) + '\n'
    gm = _own_error_or_result(load_ground_motion, str(_file('h.AT2', text.encode())), dt=0.01, duration=0.05)
    assert gm is None or (len(gm.acceleration) == 5 and np.all(np.isfinite(gm.acceleration)))


# -- the case loader --------------------------------------------------------------------------------------
_RECORD = TMP / 'tiny.txt'
_RECORD.write_text(''.join(f'{0.01 * k:.2f} {np.sin(k):.6f}\n' for k in range(40)))
_BASE = yaml.safe_load(CASE.read_text())


def _dump(doc: object) -> str:
    """``doc`` as YAML text: libyaml's emitter (the pure-Python one took a third of these tests' time), else
    PyYAML's own for what libyaml refuses (odd Unicode), so no example the loader should see is dropped."""
    try:
        return yaml.dump(doc, Dumper=yaml.CSafeDumper)
    except (yaml.YAMLError, ValueError, OverflowError):
        return yaml.safe_dump(doc)
_BASE['nodes']['numerical_node']['ros__parameters'].update(ground_motion_file=str(_RECORD), ground_motion_units='g',
                                                          duration=0.2)


def _run_config(path: Path):
    from rlt_bringup.case import load_case
    case = load_case(str(path))
    for run in list(case.runs)[:2]:
        rc = case.run_config(run)
        assert rc.numerical['dt'] > 0
    return case


@FUZZ
@given(st.binary(max_size=300))
def test_case_loader_on_any_bytes(data):
    _own_error_or_result(_run_config, _file('b.yaml', data))


@FUZZ
@given(values)
def test_case_loader_on_any_yaml_structure(doc):
    try:
        text = _dump(doc)
    except (yaml.YAMLError, ValueError, OverflowError):
        return
    _own_error_or_result(_run_config, _file('s.yaml', text.encode()))


_PARAMS = [(node, key) for node, sec in _BASE['nodes'].items() for key in sec['ros__parameters']]


@FUZZ
@given(st.lists(st.tuples(st.sampled_from(_PARAMS + [('nodes', 'x'), ('restart_node', 'nope')]), values),
                min_size=1, max_size=3), st.sampled_from([None, 'runs', 'methods', 'method_overrides', 'clock']))
def test_case_loader_on_mutated_cases(changes, top):
    import copy
    doc = copy.deepcopy(_BASE)
    for (node, key), value in changes:
        doc['nodes'].setdefault(node, {'ros__parameters': {}})
        if isinstance(doc['nodes'][node], dict) and isinstance(doc['nodes'][node].get('ros__parameters'), dict):
            doc['nodes'][node]['ros__parameters'][key] = value
    if top is not None:
        doc[top] = changes[0][1]
    try:
        text = _dump(doc)
    except (yaml.YAMLError, ValueError, OverflowError):
        return
    _own_error_or_result(_run_config, _file('m.yaml', text.encode()))


# -- --set --------------------------------------------------------------------------------------------------
@FUZZ
@given(st.lists(st.one_of(st.text(max_size=40),
                          st.builds(lambda p, v: f'{p[0]}.{p[1]}={v}', st.sampled_from(_PARAMS), st.text(max_size=15))),
                max_size=4))
def test_set_parsing_and_its_validation(items):
    from rlt_bringup.case import load_case, parse_settings
    settings_ = _own_error_or_result(parse_settings, items)
    if settings_ is None:
        return
    case = load_case(str(_file('base.yaml', yaml.safe_dump(_BASE).encode())))
    _own_error_or_result(lambda: case.run_config('rlt', settings=settings_))


# -- the controller protocol ------------------------------------------------------------------------------
@FUZZ
@given(st.binary(max_size=200))
def test_protocol_decoder_on_any_bytes(data):
    from rlt_actuator_sim import protocol as pr
    _own_error_or_result(pr.decode, data)


@FUZZ
@given(st.integers(0, 255), st.integers(0, 65535), st.integers(0, 2**32 - 1), st.integers(0, 2**64 - 1),
       st.integers(0, 2**32 - 1), st.binary(max_size=120), st.booleans())
def test_protocol_decoder_on_valid_headers(t, flags, seq, index, count, payload, exact):
    from rlt_actuator_sim import protocol as pr
    if exact:  # a payload of the length the header announces, when the type has one
        try:
            want = pr.expected_length(pr.MessageType(t), count % 16, flags) - pr.HEADER_SIZE
            count %= 16
            payload = (payload * (want // max(1, len(payload)) + 1))[:want] if payload else bytes(want)
        except (ValueError, RltError):
            pass
    data = pr.HEADER.pack(pr.MAGIC, pr.VERSION, t, flags, seq, index, count) + payload
    d = _own_error_or_result(pr.decode, data)
    if d is not None:
        assert pr.decode(pr.encode(d)).type == d.type


# -- the bag metadata reader --------------------------------------------------------------------------------
_META_KEYS = st.sampled_from(['version', 'storage_identifier', 'relative_file_paths', 'topics_with_message_count',
                              'custom_data', 'message_count', 'files', 'duration'])


@FUZZ
@given(st.one_of(st.binary(max_size=300),
                 st.builds(lambda d: yaml.safe_dump({'rosbag2_bagfile_information': d}).encode(),
                           st.dictionaries(_META_KEYS, values, max_size=5))))
def test_bag_metadata_reader(data):
    from rlt_analysis.bag import BagSource, read_metadata
    bag = TMP / 'bag'
    bag.mkdir(exist_ok=True)
    (bag / 'metadata.yaml').write_bytes(data)
    _own_error_or_result(read_metadata, bag)
    _own_error_or_result(lambda: list(BagSource(bag).messages({'/rlt/status'})))


# -- the mcap reader: damaged bags give originals or BagError --------------------------------------------------
def _small_bag() -> tuple[bytes, dict[int, np.ndarray]]:
    from test_recording import RELIABLE, _typestore, find_msg, measurement

    from rlt_recorder.mcap_storage import CHUNK_SIZE
    from rlt_recorder.recording import Recording
    assert CHUNK_SIZE > 4096
    ts = _typestore()
    bag = TMP / 'small'
    rec = Recording(bag, 'mcap', find_msg)
    rec.add_topic('/rlt/measurements', 'rlt_msgs/msg/MeasurementBlock', [RELIABLE])
    rec._writer.storage._chunk_size = 4096  # many small chunks: damage lands in headers, indexes and data
    for k in range(60):
        rec.write('/rlt/measurements', 1000 + k, measurement(ts, k, n=40))
    rec.close('test ended')
    return (bag / 'small.mcap').read_bytes(), {k: 2 * (np.arange(40) * 1e-3 + k) for k in range(60)}


_ORIG, _FORCES = _small_bag()


@FUZZ
@given(st.lists(st.tuples(st.integers(0, len(_ORIG) - 1), st.integers(1, 255)), min_size=1, max_size=20),
       st.one_of(st.none(), st.integers(0, len(_ORIG))))
def test_mcap_reader_never_returns_damaged_data(flips, cut):
    from rlt_analysis.bag import BagSource
    data = bytearray(_ORIG)
    for at, x in flips:
        data[at] ^= x
    if cut is not None:
        data = data[:cut]
    bag = TMP / 'dmg'
    bag.mkdir(exist_ok=True)
    (bag / 'dmg.mcap').write_bytes(bytes(data))
    got = _own_error_or_result(lambda: [m for _, _, m in BagSource(bag).messages({'/rlt/measurements'})])
    for m in got or []:
        np.testing.assert_array_equal(np.asarray(m.force), _FORCES[int(m.cycle)])
