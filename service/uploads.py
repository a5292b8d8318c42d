"""Streaming multipart uploads: the body goes chunk by chunk from the socket to a file in the
data directory, so a multi-GB recording never sits in memory (nor in a temporary directory
elsewhere, as Starlette's form parser would put it: it spools to the system temp dir).

python-multipart's incremental :class:`~python_multipart.multipart.MultipartParser` does the
parsing; this module only routes the part named ``file`` to disk and keeps the small text fields.
The size limit is enforced both on ``Content-Length`` and on the bytes actually received.
"""

from __future__ import annotations

import os
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from fastapi import HTTPException, Request
from python_multipart.multipart import MultipartParser, parse_options_header

MAX_FIELD_BYTES = 64 * 1024  # text fields (format, device_id) are short


@dataclass
class Upload:
    path: Path | None = None  # where the file part was written
    filename: str | None = None
    size: int = 0
    fields: dict[str, str] = field(default_factory=dict)


def _too_large(limit: int) -> HTTPException:
    return HTTPException(413, f"upload larger than the limit of {limit} bytes (IMUNOISE_MAX_UPLOAD_BYTES)")


async def receive(request: Request, tmp_dir: Path, limit: int, file_field: str = "file") -> Upload:
    """Parse a ``multipart/form-data`` request body, writing part ``file_field`` under ``tmp_dir``."""
    ctype, params = parse_options_header(request.headers.get("content-type", ""))
    if ctype != b"multipart/form-data":
        raise HTTPException(415, "send the recording as multipart/form-data with the file in the field 'file'")
    if not params.get(b"boundary"):
        raise HTTPException(400, "multipart/form-data without a boundary in its Content-Type: the body cannot be read")
    length = request.headers.get("content-length")
    if length is not None:
        try:
            if int(length) > limit + 64 * 1024:  # room for the multipart framing
                raise _too_large(limit)
        except ValueError:
            raise HTTPException(400, "bad Content-Length header") from None

    try:
        tmp_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise HTTPException(507, f"cannot store the upload: {e.strerror or e}") from None
    up = Upload()
    state: dict = {"headers": {}, "hname": b"", "hvalue": b"", "name": None, "fh": None, "buf": None, "error": None,
                   "parts": 0, "file_done": False, "ended": False}

    def on_part_begin():
        state.update(headers={}, hname=b"", hvalue=b"", name=None, fh=None, buf=None)
        state["parts"] += 1

    def on_header_field(data, start, end):
        state["hname"] += data[start:end]

    def on_header_value(data, start, end):
        state["hvalue"] += data[start:end]

    def on_header_end():
        state["headers"][state["hname"].decode("latin-1").lower()] = state["hvalue"]
        state["hname"], state["hvalue"] = b"", b""

    def on_headers_finished():
        _, disp = parse_options_header(state["headers"].get("content-disposition", b""))
        name = disp.get(b"name", b"").decode("utf-8", "replace")
        state["name"] = name
        if name == file_field and b"filename" in disp:
            if up.path is not None:
                state["error"] = HTTPException(422, f"more than one '{file_field}' part; upload one recording at a time")
                return
            up.filename = disp[b"filename"].decode("utf-8", "replace")
            up.path = tmp_dir / f"{uuid.uuid4().hex}.part"
            state["fh"] = open(up.path, "wb")  # noqa: SIM115 - closed in on_part_end / finally
        elif disp.get(b"filename"):  # a file, in another field: say where it belongs (an empty file
            # input of a form, filename "", is no file)
            state["error"] = HTTPException(422, f"the file came in the form field {name!r}; send it in the field "
                                                f"'{file_field}'")
        else:
            state["buf"] = bytearray()

    def on_part_data(data, start, end):
        n = end - start
        if state["fh"] is not None:
            up.size += n
            if up.size > limit:
                state["error"] = _too_large(limit)
                return
            state["fh"].write(data[start:end])
        elif state["buf"] is not None:
            if len(state["buf"]) + n > MAX_FIELD_BYTES:
                state["error"] = HTTPException(413, f"form field {state['name']!r} is longer than {MAX_FIELD_BYTES} bytes")
                return
            state["buf"] += data[start:end]

    def on_part_end():
        if state["fh"] is not None:
            state["fh"].close()
            state["fh"] = None
            state["file_done"] = True  # the file part ended at its boundary: nothing was cut off
        elif state["buf"] is not None and state["name"]:
            up.fields[state["name"]] = state["buf"].decode("utf-8", "replace")

    parser = MultipartParser(params[b"boundary"], callbacks={
        "on_part_begin": on_part_begin, "on_header_field": on_header_field, "on_header_value": on_header_value,
        "on_header_end": on_header_end, "on_headers_finished": on_headers_finished,
        "on_part_data": on_part_data, "on_part_end": on_part_end, "on_end": lambda: state.update(ended=True),
    })
    try:
        async for chunk in request.stream():
            if chunk:
                parser.write(chunk)
            if state["error"] is not None:
                raise state["error"]
        parser.finalize()
        if state["error"] is not None:
            raise state["error"]
        # python-multipart's finalize() does not check that the body reached its closing boundary:
        # a connection cut mid-file would otherwise be stored as a good, shorter recording
        if up.path is not None and not state["file_done"]:
            raise HTTPException(400, "incomplete upload: the body ended inside the file part")
        if state["parts"] and not state["ended"]:
            raise HTTPException(400, "incomplete upload: the body ended before the closing multipart boundary")
    except HTTPException:
        discard(up)
        raise
    except OSError as e:  # the data directory: full, read-only, over a quota (not the client's fault)
        discard(up)
        raise HTTPException(507, f"cannot store the upload: {e.strerror or e}") from None
    except Exception as e:  # malformed multipart framing
        discard(up)
        raise HTTPException(400, f"malformed multipart body: {' '.join(str(e).split()) or type(e).__name__}") from None
    finally:
        if state["fh"] is not None:
            try:
                state["fh"].close()
            except OSError:  # its buffer could not be written either: the error above says why
                pass
    return up


#: a ``.part`` file not written for this long belongs to no live upload (each chunk received
#: touches it): the service that received it was killed, or the machine went down
STALE_PART_S = 24 * 3600


def sweep_stale(tmp_dir: Path, max_age_s: float = STALE_PART_S) -> int:
    """Remove the ``.part`` files of uploads cut off by a crash (untouched for ``max_age_s``);
    returns how many. Fresh ones are left: another worker of the service may be receiving them."""
    import time

    removed = 0
    cutoff = time.time() - max_age_s
    try:
        entries = list(os.scandir(tmp_dir))
    except OSError:
        return 0
    for e in entries:
        try:
            if e.name.endswith(".part") and e.is_file(follow_symlinks=False) and e.stat().st_mtime < cutoff:
                os.unlink(e.path)
                removed += 1
        except OSError:  # gone meanwhile, or not ours to remove: leave it
            pass
    return removed


def discard(up: Upload) -> None:
    if up.path is not None:
        try:
            os.unlink(up.path)
        except FileNotFoundError:
            pass
