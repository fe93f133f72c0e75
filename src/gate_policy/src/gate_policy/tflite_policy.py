"""Loads and runs the exported TFLite actor on the vehicle (Python 3.8, Raspberry Pi).

Contract (written by ``gate_td3.export``): float32 ``[1, D]`` observation in (D = 8, the
paper's gate-frame state, or 12 on a course: plus the next gate's pose; ``actor.json``'s
``input.shape`` and ``input.layout`` say which, a file without them is 8), float32 ``[1, 4]``
normalised action out; ``actor.json`` beside the model holds its sha256 (checked before the
interpreter sees the bytes). Imports only numpy and a TFLite runtime
(``tflite_runtime``, else ``ai_edge_litert``), so the vehicle needs nothing else.
"""
import hashlib
import json
import os
import struct
import time

import numpy as np

#: The model's tensor contract: one observation in, one normalised action out. INPUT_SHAPE is
#: the paper's (and the default of an actor.json without an input shape); a course actor's
#: input is ``(1, 12)`` or ``(1, 16)`` (``input.shape`` of its actor.json,
#: :attr:`TFLitePolicy.input_shape`).
INPUT_SHAPE = (1, 8)
#: Observation sizes an exported actor may take (gate_sim.core.course_obs.OBS_LAYOUTS: "gate" 8,
#: "gate+next" 12, "gate+next+passed" 16).
INPUT_SIZES = (8, 12, 16)
OUTPUT_SHAPE = (1, 4)
TENSOR_DTYPE = np.float32

#: The TFLite flatbuffer file identifier (bytes 4..8) and the schema version it must declare.
_TFLITE_IDENTIFIER = b"TFL3"
_TFLITE_SCHEMA_VERSION = 3


class PolicyLoadError(RuntimeError):
    """The policy files are missing, corrupt, do not match each other, or break the contract."""


def default_json_path(path_tflite):
    """Metadata path beside a model file: ``dir/actor.tflite`` -> ``dir/actor.json``."""
    return os.path.splitext(str(path_tflite))[0] + ".json"


def file_sha256(path, chunk_size=1 << 20):
    """Hex sha256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while True:
            block = f.read(chunk_size)
            if not block:
                break
            digest.update(block)
    return digest.hexdigest()


def load_interpreter_class():
    """``(Interpreter class, module name)``: tflite_runtime if importable, else ai_edge_litert."""
    try:
        from tflite_runtime.interpreter import Interpreter
        return Interpreter, "tflite_runtime.interpreter"
    except ImportError:
        pass
    try:
        from ai_edge_litert.interpreter import Interpreter
        return Interpreter, "ai_edge_litert.interpreter"
    except ImportError:
        raise PolicyLoadError(
            "no TFLite interpreter available: install tflite-runtime (vehicle) or ai-edge-litert"
        )


# --------------------------------------------------------------------------------------------
# Structural check of the flatbuffer before it reaches the interpreter. tflite_runtime 2.14 does
# not verify the buffer and can crash the process (SIGSEGV) on a truncated file, so the offsets
# that the interpreter follows are bounds-checked here first. The sha256 check already catches
# any change to the file after export; this guards against a file whose metadata was rewritten
# to match a bad file, and gives a clear error instead of a crash.
# --------------------------------------------------------------------------------------------


class _FlatbufferError(ValueError):
    pass


class _Table(object):
    """Minimal read-only view of one flatbuffer table with bounds checks."""

    def __init__(self, buf, pos, what):
        self.buf = buf
        self.pos = pos
        self.what = what
        size = len(buf)
        if pos < 0 or pos + 4 > size:
            raise _FlatbufferError("%s: table offset %d out of range" % (what, pos))
        vtable = pos - struct.unpack_from("<i", buf, pos)[0]
        if vtable < 0 or vtable + 4 > size:
            raise _FlatbufferError("%s: vtable offset %d out of range" % (what, vtable))
        vt_size, tbl_size = struct.unpack_from("<HH", buf, vtable)
        if vt_size < 4 or vt_size % 2 or vtable + vt_size > size or pos + tbl_size > size:
            raise _FlatbufferError("%s: bad vtable" % what)
        self.vtable = vtable
        self.vt_size = vt_size
        self.tbl_size = tbl_size

    def _field_pos(self, index, width):
        entry = 4 + 2 * index
        if entry + 2 > self.vt_size:
            return None
        off = struct.unpack_from("<H", self.buf, self.vtable + entry)[0]
        if off == 0:
            return None
        if off + width > self.tbl_size:
            raise _FlatbufferError("%s: field %d outside its table" % (self.what, index))
        return self.pos + off

    def scalar(self, index, fmt, default):
        p = self._field_pos(index, struct.calcsize(fmt))
        return default if p is None else struct.unpack_from("<" + fmt, self.buf, p)[0]

    def _target(self, index):
        p = self._field_pos(index, 4)
        if p is None:
            return None
        target = p + struct.unpack_from("<I", self.buf, p)[0]
        if target + 4 > len(self.buf):
            raise _FlatbufferError("%s: field %d points outside the file" % (self.what, index))
        return target

    def vector(self, index, elem_size):
        """(start, length) of a vector field, bounds-checked; (0, 0) when absent."""
        v = self._target(index)
        if v is None:
            return 0, 0
        n = struct.unpack_from("<I", self.buf, v)[0]
        if v + 4 + n * elem_size > len(self.buf):
            raise _FlatbufferError("%s: vector field %d runs past the end" % (self.what, index))
        return v + 4, n

    def ints(self, index):
        start, n = self.vector(index, 4)
        return struct.unpack_from("<%di" % n, self.buf, start) if n else ()

    def tables(self, index, what):
        start, n = self.vector(index, 4)
        out = []
        for i in range(n):
            p = start + 4 * i
            out.append(_Table(self.buf, p + struct.unpack_from("<I", self.buf, p)[0],
                              "%s[%d]" % (what, i)))
        return out

    def table(self, index, what):
        t = self._target(index)
        return None if t is None else _Table(self.buf, t, what)


def check_tflite_structure(buf):
    """Bounds-check the parts of a TFLite flatbuffer the interpreter follows; raise ValueError.

    Field indices follow the TFLite schema (``tensorflow/compiler/mlir/lite/schema/schema.fbs``):
    Model(version 0, operator_codes 1, subgraphs 2, description 3, buffers 4, metadata 6,
    signature_defs 7), OperatorCode(custom_code 1), SubGraph(tensors 0, inputs 1, outputs 2,
    operators 3, name 4), Tensor(shape 0, buffer 2, name 3, quantization 4, shape_signature 7),
    Operator(opcode_index 0, inputs 1, outputs 2, builtin_options 4), Buffer(data 0, offset 1,
    size 2), Metadata(name 0, buffer 1), SignatureDef(inputs 0, outputs 1, signature_key 2,
    subgraph_index 4), TensorMap(name 0).
    """
    if len(buf) < 16:
        raise _FlatbufferError("file is only %d bytes" % len(buf))
    if bytes(buf[4:8]) != _TFLITE_IDENTIFIER:
        raise _FlatbufferError("not a TFLite flatbuffer (identifier %r)" % bytes(buf[4:8]))
    model = _Table(buf, struct.unpack_from("<I", buf, 0)[0], "model")
    version = model.scalar(0, "I", 0)
    if version != _TFLITE_SCHEMA_VERSION:
        raise _FlatbufferError("schema version %d, expected %d" % (version, _TFLITE_SCHEMA_VERSION))
    opcodes = model.tables(1, "operator_codes")
    for oc in opcodes:
        oc.vector(1, 1)
    buffers = model.tables(4, "buffers")
    for b in buffers:
        b.vector(0, 1)
        offset, size = b.scalar(1, "Q", 0), b.scalar(2, "Q", 0)
        if offset > 1 and offset + size > len(buf):
            raise _FlatbufferError("%s: external data runs past the end" % b.what)
    for md in model.tables(6, "metadata"):
        md.vector(0, 1)
        if md.scalar(1, "I", 0) >= len(buffers):
            raise _FlatbufferError("%s: buffer index out of range" % md.what)
    model.vector(3, 1)
    subgraphs = model.tables(2, "subgraphs")
    if not subgraphs:
        raise _FlatbufferError("model has no subgraph")
    for sg in subgraphs:
        tensors = sg.tables(0, sg.what + ".tensors")
        for t in tensors:
            t.ints(0)
            t.vector(3, 1)
            t.ints(7)
            t.table(4, t.what + ".quantization")
            if t.scalar(2, "I", 0) >= max(len(buffers), 1):
                raise _FlatbufferError("%s: buffer index out of range" % t.what)
        for idx in sg.ints(1) + sg.ints(2):
            if not 0 <= idx < len(tensors):
                raise _FlatbufferError("%s: io tensor index %d out of range" % (sg.what, idx))
        for op in sg.tables(3, sg.what + ".operators"):
            if op.scalar(0, "I", 0) >= len(opcodes):
                raise _FlatbufferError("%s: opcode index out of range" % op.what)
            for idx in op.ints(1) + op.ints(2):
                if not -1 <= idx < len(tensors):
                    raise _FlatbufferError("%s: tensor index %d out of range" % (op.what, idx))
            op.table(4, op.what + ".builtin_options")
        sg.vector(4, 1)
    for sd in model.tables(7, "signature_defs"):
        sd.vector(2, 1)
        if sd.scalar(4, "I", 0) >= len(subgraphs):
            raise _FlatbufferError("%s: subgraph index out of range" % sd.what)
        for tm in sd.tables(0, sd.what + ".inputs") + sd.tables(1, sd.what + ".outputs"):
            tm.vector(0, 1)


# --------------------------------------------------------------------------------------------


class TFLitePolicy(object):
    """The exported actor, ready to call: ``policy(obs) -> (4,) float64 normalised action``.

    :param path_tflite: the ``.tflite`` model written by :func:`gate_td3.export.export_actor`.
    :param path_json: its metadata; default :func:`default_json_path` of the model path.
    :param num_threads: interpreter threads (1 is fastest for this small MLP).
    :raises PolicyLoadError: missing or unreadable files, invalid metadata, sha256 mismatch,
        corrupt model, or input/output tensors other than float32 [1, D] -> [1, 4] with the
        D of actor.json's ``input.shape`` (8, 12 or 16).

    Attributes: ``metadata`` (the parsed json), ``action_scale`` ((4,) float64 from the
    metadata), ``sha256``, ``interpreter_module`` (which runtime is in use), ``input_shape``
    (``(1, D)``), ``obs_dim`` (D), ``layout`` (actor.json's ``input.layout``; None when absent).
    """

    def __init__(self, path_tflite, path_json=None, num_threads=1):
        path_tflite = os.path.abspath(str(path_tflite))
        path_json = default_json_path(path_tflite) if path_json is None else str(path_json)
        self.path = path_tflite
        self.path_json = path_json

        if not os.path.isfile(path_tflite):
            raise PolicyLoadError("policy model file not found: %s" % path_tflite)
        if not os.path.isfile(path_json):
            raise PolicyLoadError(
                "policy metadata file not found: %s (every exported model has its json beside "
                "it; refusing to run a model without its metadata)" % path_json)
        try:
            with open(path_json, "r") as f:
                meta = json.load(f)
        except (OSError, ValueError) as e:
            raise PolicyLoadError("policy metadata %s is not valid JSON: %s" % (path_json, e))
        if not isinstance(meta, dict) or not isinstance(meta.get("sha256"), str):
            raise PolicyLoadError("policy metadata %s has no sha256 entry" % path_json)
        self.metadata = meta

        try:
            with open(path_tflite, "rb") as f:
                content = f.read()
        except OSError as e:
            raise PolicyLoadError("cannot read policy model %s: %s" % (path_tflite, e))
        self.sha256 = hashlib.sha256(content).hexdigest()
        if self.sha256 != meta["sha256"].lower():
            raise PolicyLoadError(
                "policy model sha256 mismatch: %s does not match its metadata %s (sha256 %s, "
                "expected %s): file changed or truncated after export, or the json belongs to "
                "another model"
                % (path_tflite, path_json, self.sha256, meta["sha256"]))
        try:
            check_tflite_structure(content)
        except (ValueError, struct.error) as e:
            raise PolicyLoadError("policy model %s is corrupt: %s" % (path_tflite, e))

        self.input_shape = self._declared_input_shape(meta)
        self.obs_dim = self.input_shape[1]
        layout = meta["input"].get("layout")
        if layout is not None and not isinstance(layout, str):
            raise PolicyLoadError("policy metadata %s: input.layout must be a string, got %r"
                                  % (path_json, layout))
        self.layout = layout
        self._check_declared(meta, "input", self.input_shape)
        self._check_declared(meta, "output", OUTPUT_SHAPE)
        scale = meta.get("action_scale")
        try:
            self.action_scale = np.asarray(scale, dtype=np.float64).reshape(OUTPUT_SHAPE[1])
        except (TypeError, ValueError):
            raise PolicyLoadError("policy metadata %s: bad action_scale %r" % (path_json, scale))

        interpreter_cls, self.interpreter_module = load_interpreter_class()
        try:
            # The bytes already verified above are what run: no second read of the file.
            self._model_content = content  # the runtime may not own a copy of the buffer
            self._interpreter = interpreter_cls(model_content=content, num_threads=num_threads)
            self._interpreter.allocate_tensors()
            inputs = self._interpreter.get_input_details()
            outputs = self._interpreter.get_output_details()
        except Exception as e:  # the runtimes raise ValueError / RuntimeError for bad models
            raise PolicyLoadError("policy model %s is corrupt or unsupported by %s: %s"
                                  % (path_tflite, self.interpreter_module, e))
        self._in_index = self._check_tensors(inputs, "input", self.input_shape)
        self._out_index = self._check_tensors(outputs, "output", OUTPUT_SHAPE)
        self._in = np.zeros(self.input_shape, dtype=TENSOR_DTYPE)

    def _declared_input_shape(self, meta):
        """``(1, D)`` of actor.json's ``input.shape`` (when it has none, :data:`INPUT_SHAPE`,
        and :meth:`_check_declared` refuses the file)."""
        entry = meta.get("input")
        if not isinstance(entry, dict):
            raise PolicyLoadError("policy metadata %s has no 'input' entry" % self.path_json)
        shape = entry.get("shape")
        if shape is None:
            return INPUT_SHAPE
        ok = isinstance(shape, list) and len(shape) == 2 and shape[0] == 1 \
            and shape[1] in INPUT_SIZES and not any(isinstance(v, bool) for v in shape)
        if not ok:
            raise PolicyLoadError("policy metadata %s declares input shape %r, expected [1, D] "
                                  "with D one of %s" % (self.path_json, shape, list(INPUT_SIZES)))
        return (1, int(shape[1]))

    def _check_declared(self, meta, key, shape):
        entry = meta.get(key)
        if not isinstance(entry, dict):
            raise PolicyLoadError("policy metadata %s has no %r entry" % (self.path_json, key))
        if list(entry.get("shape", ())) != list(shape) or entry.get("dtype") != "float32":
            raise PolicyLoadError(
                "policy metadata %s declares %s %s %s, expected float32 %s"
                % (self.path_json, key, entry.get("dtype"), entry.get("shape"), list(shape)))

    def _check_tensors(self, details, what, shape):
        if len(details) != 1:
            raise PolicyLoadError("policy model %s has %d %s tensors, expected 1"
                                  % (self.path, len(details), what))
        d = details[0]
        got_shape = tuple(int(s) for s in d["shape"])
        if got_shape != shape or np.dtype(d["dtype"]) != np.dtype(TENSOR_DTYPE):
            raise PolicyLoadError(
                "policy model %s: %s tensor is %s %s, expected float32 %s"
                % (self.path, what, np.dtype(d["dtype"]).name, list(got_shape), list(shape)))
        return d["index"]

    def __call__(self, obs):
        """Normalised action for one raw observation.

        :param obs: D floats (shape (D,) or (1, D), D = :attr:`obs_dim`), SI units, gate frame,
            metadata order.
        :return: (4,) float64 in [-1, 1] (vx, vy, vz, yaw rate), before the action scale.
        :raises ValueError: wrong shape, or a value that is not finite as float32.
        """
        a = np.asarray(obs)
        shape = self.input_shape
        if a.shape != shape[1:] and a.shape != shape:
            raise ValueError("observation must have shape (%d,) or (1, %d), got %s"
                             % (shape[1], shape[1], a.shape))
        buf = self._in
        try:
            buf[...] = a.reshape(shape)
        except (TypeError, ValueError):
            raise ValueError("observation is not numeric: %r" % (obs,))
        if not np.isfinite(buf).all():
            raise ValueError("observation has non-finite entries (as float32): %s" % (a,))
        interp = self._interpreter
        interp.set_tensor(self._in_index, buf)
        interp.invoke()
        out = interp.get_tensor(self._out_index).reshape(OUTPUT_SHAPE[1]).astype(np.float64)
        if not np.isfinite(out).all():
            raise RuntimeError("policy produced a non-finite action %s for %s" % (out, a))
        return out


def bench_inference(path, n=5000, path_json=None, warmup=200, seed=0):
    """Mean microseconds per :class:`TFLitePolicy` call (validation included), after a warm-up.

    :param path: the ``.tflite`` model (its json beside it unless ``path_json`` is given).
    :param n: timed calls, cycling through 256 random observations.
    """
    policy = TFLitePolicy(path, path_json)
    rng = np.random.RandomState(seed)
    obs = rng.uniform(-1.0, 1.0, size=(256, policy.obs_dim)).astype(np.float32)
    for i in range(warmup):
        policy(obs[i % 256])
    t0 = time.perf_counter()
    for i in range(n):
        policy(obs[i % 256])
    return (time.perf_counter() - t0) / n * 1e6
