"""A bounded check that an ``http(s)://`` MLflow tracking server answers, before a run talks to it.

MLflow's client retries a dead server for minutes (seven retries with backoff, each with a long timeout)
and then prints a long chain of tracebacks; one short request to the server's ``/health`` endpoint tells
a user in seconds which URI is wrong. Database and file URIs need no server and are not checked.
"""

from __future__ import annotations

import urllib.error
import urllib.request

#: Seconds the health request may take before the server counts as not answering.
HEALTH_TIMEOUT_S = 5.0


class TrackingServerError(ConnectionError):
    """The MLflow tracking server of a run does not answer; the message names the URI."""


def check_tracking_server(uri: str, timeout: float = HEALTH_TIMEOUT_S) -> None:
    """Raise ``TrackingServerError`` when ``uri`` is an http(s) URI whose server does not answer."""
    if not uri.startswith(("http://", "https://")):
        return
    url = uri.rstrip("/") + "/health"
    try:
        with urllib.request.urlopen(url, timeout=timeout) as response:
            response.read(64)
    except urllib.error.HTTPError as err:
        if err.code < 500:
            return  # something answers (a proxy without /health, an auth wall): let MLflow say more
        reason = f"HTTP {err.code}"
    except (urllib.error.URLError, TimeoutError, OSError) as err:
        reason = str(getattr(err, "reason", err))
    else:
        return
    raise TrackingServerError(
        f"MLflow tracking server {uri} does not answer ({reason} within {timeout:.0f} s); start it or set "
        "MLFLOW_TRACKING_URI / logging.tracking_uri to a running server or a sqlite:/// store"
    )
