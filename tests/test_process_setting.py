"""ProcessSetting: overlapping holders in different threads leave the original value behind."""

import threading

from nrp_core.process_setting import ProcessSetting


def test_interleaved_holders_restore_the_original_value():
    state = {"value": "original"}

    def change():
        previous = state["value"]
        state["value"] = "changed"
        return previous

    setting = ProcessSetting(change, lambda previous: state.update(value=previous))
    a_in, b_in, a_out = threading.Event(), threading.Event(), threading.Event()
    seen = {}

    def first():  # enters first, leaves while the second still holds the setting
        with setting.held():
            a_in.set()
            b_in.wait(5)
        seen["after_first_left"] = state["value"]
        a_out.set()

    def second():
        a_in.wait(5)
        with setting.held():
            b_in.set()
            a_out.wait(5)
            seen["second_inside"] = state["value"]

    threads = [threading.Thread(target=first), threading.Thread(target=second)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(10)
    assert seen == {"after_first_left": "changed", "second_inside": "changed"}
    assert state["value"] == "original"  # a save-change-restore per holder would leave "changed"


def test_a_failing_block_still_restores():
    state = {"value": 1}
    setting = ProcessSetting(lambda: state.update(value=2) or 1, lambda v: state.update(value=v))
    try:
        with setting.held():
            assert state["value"] == 2
            raise RuntimeError("inside")
    except RuntimeError:
        pass
    assert state["value"] == 1
