"""analysis.io._common.captured_stdout: what one reading thread's parser prints, not the process's.

contextlib.redirect_stdout, which the DataFlash and ULog readers used before, swaps sys.stdout for
every thread; two overlapping redirections then restore each other's buffers and leave a
StringIO as sys.stdout for good. Here captures overlap on purpose, in a fixed interleaving.
"""

from __future__ import annotations

import io
import sys
import threading

from imunoise.analysis.io._common import captured_stdout


def test_overlapping_captures_keep_their_own_output_and_restore_the_stream(monkeypatch):
    real = io.StringIO()
    monkeypatch.setattr(sys, "stdout", real)
    a_in, b_in, a_out = threading.Event(), threading.Event(), threading.Event()
    got = {}

    def reader_a():
        with captured_stdout() as buf:
            a_in.set()
            b_in.wait(5)
            print("bad header a")
        got["a"] = buf.getvalue()
        a_out.set()

    def reader_b():
        a_in.wait(5)
        with captured_stdout() as buf:
            b_in.set()
            a_out.wait(5)  # a leaves first: with redirect_stdout b would then restore a's buffer
            print("bad header b")
        got["b"] = buf.getvalue()

    ta, tb = threading.Thread(target=reader_a), threading.Thread(target=reader_b)
    ta.start(), tb.start()
    a_in.wait(5)
    b_in.wait(5)
    print("the service's own line")  # another thread, while both capture
    ta.join(5), tb.join(5)
    assert got == {"a": "bad header a\n", "b": "bad header b\n"}
    assert sys.stdout is real
    assert real.getvalue() == "the service's own line\n"


def test_a_capture_inside_a_capture_and_after_an_error(monkeypatch):
    real = io.StringIO()
    monkeypatch.setattr(sys, "stdout", real)
    try:
        with captured_stdout() as outer:
            print("one")
            with captured_stdout() as inner:
                print("inner")
            print("one again")
            raise ValueError("a damaged file")
    except ValueError:
        pass
    assert inner.getvalue() == "inner\n"
    assert sys.stdout is real and outer.getvalue() == "one\none again\n"
    print("two")
    assert real.getvalue() == "two\n"


def test_other_threads_print_nothing_when_there_is_no_stdout(monkeypatch):
    """sys.stdout None (pythonw, some daemons): print() writes nothing; it must not fail in
    another thread while a reader captures."""
    monkeypatch.setattr(sys, "stdout", None)
    inside, done, errors = threading.Event(), threading.Event(), []

    def reader():
        with captured_stdout() as buf:
            inside.set()
            done.wait(5)
            print("mine")
        errors.append(buf.getvalue())

    th = threading.Thread(target=reader)
    th.start()
    inside.wait(5)
    try:
        print("nobody hears this")
    except Exception as e:  # noqa: BLE001 - the failure this test is about
        errors.append(e)
    done.set()
    th.join(5)
    assert errors == ["mine\n"] and sys.stdout is None
