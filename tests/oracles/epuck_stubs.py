"""Stand-ins for the heavy imports of unifr-api-epuck 1.3.11, so that its WiFi client
(`unifr_api_epuck.epuck.epuck_wifi.WifiEpuck`) imports with numpy alone.

epuck_wifi.py imports torch, cv2 and the YOLO helpers at its top for its camera
object detection, and epuck.py imports socketio for its web monitor; none of them is
used by the calls the tests make (connect, set_speed, go_on, sensor getters). Each stub
raises if anything does call it, so a test cannot silently depend on one."""
import sys
import types


def _module(name, **attrs):
    m = types.ModuleType(name)
    m.__dict__.update(attrs)
    sys.modules[name] = m


def _unavailable(*_a, **_k):
    raise RuntimeError("stubbed out in the oracle tests (no torch/cv2/YOLO here)")


class _SocketIoClient:
    """socketio.Client(): built in a class body and used as a bare @sio.event there."""

    def event(self, f=None, *_a, **_k):
        return f if callable(f) else (lambda g: g)

    def on(self, *_a, **_k):
        return lambda f: f

    def emit(self, *_a, **_k):
        pass

    def connect(self, *_a, **_k):
        raise ConnectionError("socketio is stubbed out in the oracle tests")

    def disconnect(self, *_a, **_k):
        pass


_module("torch", from_numpy=_unavailable)
_module("cv2", MORPH_RECT=0)  # a default argument value at class definition
_module("socketio", Client=_SocketIoClient)
_module("unifr_api_epuck.epuck.models.helper", non_max_suppression=_unavailable, plot_detection=_unavailable)
_module("unifr_api_epuck.epuck.models.yolo", attempt_load=_unavailable)
