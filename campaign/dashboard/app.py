"""The dashboard's web application: a Starlette app over one open store.

Pages (HTML, drawn by ``templates/`` and brought to life by ``static/dashboard.js``) and the JSON they
poll:

- ``/``: every campaign (``/api/campaigns``, polled);
- ``/campaign/NAME``: one campaign (``/api/campaigns/NAME/live`` polled; when what it says changes,
  ``/figures`` and ``/trials`` again; ``/heatmap`` for a sweep; ``/replay/TRIAL`` renders a replay GIF, then
  served from ``/replays/KEY.gif``);
- ``/compare?c=NAME&c=NAME``: several campaigns side by side (``/api/compare``);
- ``/static/``: the page's script and style, and plotly.js from the installed ``plotly`` package (no
  network is needed).

Read-only: every handler reads the store through ``campaign.store.repository`` (the dashboard's reads are
short read-only transactions) and nothing writes to it; notes and tags come from ``campaign note`` and
``campaign tag``. Every input is parsed and bounded before a query (names looked up, never spliced; a trial
id an integer; page size, sort column and filters from fixed sets or as numbers), and an unknown campaign
or trial is a 404 page, never a traceback. Responses carry a Content-Security-Policy that runs only the
dashboard's own scripts. Bound to a loopback address, the app also refuses requests for any other host
name (a page elsewhere cannot reach it through DNS rebinding).
"""

from __future__ import annotations

import importlib.resources
import logging
import traceback
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

from jinja2 import Environment, FileSystemLoader, select_autoescape
from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException
from starlette.middleware import Middleware
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.requests import Request
from starlette.responses import FileResponse, HTMLResponse, JSONResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from campaign.dashboard.replays import ReplayBusyError, ReplayError, Replays, usable_folder
from campaign.dashboard.views import NotFound, Views, parse_thresholds
from campaign.errors import CampaignError, UsageError
from campaign.store.engine import Store, display_url

log = logging.getLogger("campaign.dashboard")

#: How often the pages poll the store, in seconds (``campaign dashboard --poll``).
DEFAULT_POLL_S = 2.0
#: The header the page sends with a replay request (``api_replay``).
REPLAY_HEADER = "x-dashboard"
#: The host names a dashboard bound to a loopback address answers to.
LOOPBACK_HOSTS = ["127.0.0.1", "localhost", "::1", "[::1]"]
#: Every response's security headers: only the dashboard's own scripts run, from its own address. plotly.js
#: injects styles inline, and its WebGL traces (parallel coordinates, the scatters) compile their draw calls
#: with ``Function`` (regl), so styles and eval are allowed; plotly's strict bundle, which would not need
#: eval, is not in the Python package.
SECURITY_HEADERS = [
    (
        b"content-security-policy",
        b"default-src 'self'; script-src 'self' 'unsafe-eval'; style-src 'self' 'unsafe-inline'; "
        b"img-src 'self' data: blob:; connect-src 'self'; worker-src 'self' blob:; "
        b"frame-ancestors 'none'; base-uri 'none'; form-action 'self'",
    ),
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"DENY"),
    (b"referrer-policy", b"no-referrer"),
]


def package_folder(name: str) -> Path:
    return Path(str(importlib.resources.files("campaign.dashboard") / name))


def plotly_js() -> Path:
    """plotly.js as the installed ``plotly`` package ships it."""
    path = Path(str(importlib.resources.files("plotly") / "package_data" / "plotly.min.js"))
    if not path.is_file():
        raise UsageError(f"plotly.js is missing from the installed plotly package (looked for {path})")
    return path


class _SecurityHeaders:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                message.setdefault("headers", [])
                message["headers"] = [*message["headers"], *SECURITY_HEADERS]
            await send(message)

        await self.app(scope, receive, with_headers)


def create_app(
    store: Store,
    *,
    cache: Path | None = None,
    poll_s: float = DEFAULT_POLL_S,
    allowed_hosts: list[str] | None = None,
) -> Starlette:
    """The dashboard over ``store`` (opened by the caller, read-only use). ``cache``: the replay folder
    (``replays.usable_folder``); ``allowed_hosts``: the Host names answered (None: any)."""
    views = Views(store)
    replays = Replays(store.url, display_url(store.url), usable_folder(cache))
    templates = Environment(
        loader=FileSystemLoader(package_folder("templates")),
        autoescape=select_autoescape(["html"]),
        auto_reload=False,
    )
    plotly = plotly_js()
    label = display_url(store.url)

    def render(name: str, status: int = 200, **context: Any) -> HTMLResponse:
        context.setdefault("data", {"page": "error"})
        page = templates.get_template(name).render(store=label, poll_ms=int(poll_s * 1000), **context)
        return HTMLResponse(page, status_code=status)

    def api(handler: Callable[[Request], Any]) -> Callable[[Request], Response]:
        """A JSON endpoint: its document, or ``{"error": ...}`` with 404 (unknown campaign), 400 (bad input)
        or 503 (the store did not answer)."""

        def endpoint(request: Request) -> Response:
            try:
                return JSONResponse(handler(request))
            except NotFound as exc:
                return JSONResponse({"error": str(exc)}, status_code=404)
            except UsageError as exc:
                return JSONResponse({"error": str(exc)}, status_code=400)
            except CampaignError as exc:
                return JSONResponse({"error": str(exc)[:500]}, status_code=503)

        return endpoint

    def page(handler: Callable[[Request], HTMLResponse]) -> Callable[[Request], Response]:
        def endpoint(request: Request) -> Response:
            try:
                return handler(request)
            except NotFound as exc:
                return render("error.html", 404, title="Not found", message=str(exc))
            except UsageError as exc:
                return render("error.html", 400, title="Bad request", message=str(exc))
            except CampaignError as exc:
                return render("error.html", 503, title="The store did not answer", message=str(exc)[:500])

        return endpoint

    # --- pages -------------------------------------------------------------------------------------

    def index(request: Request) -> HTMLResponse:
        return render("index.html", title="Campaigns", data={"page": "index"})

    def campaign_page(request: Request) -> HTMLResponse:
        info = views.campaign(request.path_params["name"])
        context = views.page(info)
        thresholds = request.query_params.get("thresholds")
        parse_thresholds(thresholds)  # a bad value is a 400 page now, not a broken chart later
        data = {"page": "campaign", **context, "spec_text": None, "thresholds_query": thresholds or ""}
        return render("campaign.html", title=info.name, campaign=context, data=data)

    def compare_page(request: Request) -> HTMLResponse:
        names = request.query_params.getlist("c")
        document = views.compare(names)
        return render(
            "compare.html",
            title="Compare",
            names=document["campaigns"],
            data={"page": "compare", "names": document["campaigns"]},
        )

    # --- the API ----------------------------------------------------------------------------------

    def api_campaigns(request: Request) -> Any:
        return views.campaigns()

    def api_live(request: Request) -> Any:
        return views.live(request.path_params["name"])

    def api_figures(request: Request) -> Any:
        info = views.campaign(request.path_params["name"])
        thresholds = parse_thresholds(request.query_params.get("thresholds"))
        return views.figures(info, thresholds, complete=request.query_params.get("quick") != "1")

    def api_heatmap(request: Request) -> Any:
        info = views.campaign(request.path_params["name"])
        return views.heatmap(info, request.query_params.get("x", ""), request.query_params.get("y", ""))

    def api_trials(request: Request) -> Any:
        info = views.campaign(request.path_params["name"])
        return views.trials(info, request.query_params)

    def api_compare(request: Request) -> Any:
        return views.compare(request.query_params.getlist("c"))

    async def api_replay(request: Request) -> Response:
        trial_id = request.path_params["trial_id"]
        if request.headers.get(REPLAY_HEADER) != "1":
            # The one request that costs CPU: a page elsewhere could send it (an <img> needs no permission)
            # but cannot add a header to it without asking first, which this server never answers.
            message = f"a replay is rendered for the dashboard's own pages only (header {REPLAY_HEADER}: 1)"
            return JSONResponse({"error": message}, status_code=403)
        try:
            if trial_id > 2**63 - 1:
                raise NotFound(f"no trial {trial_id}")
            info = await run_in_threadpool(views.campaign, request.path_params["name"])
            trial = await run_in_threadpool(views.trial, info, trial_id)
            from campaign.dashboard.views import observable

            if not observable(info.task):
                raise UsageError(f"task {info.task} is analytic: it has no simulated rollout to replay")
            if trial.status not in ("ok", "failed", "diverged", "timeout", "aborted"):
                raise UsageError(f"trial {trial_id} has no outcome yet ({trial.status})")
            campaign = {
                "id": info.id,
                "created_at": info.created_at.isoformat(),
                "spec_hash": info.spec_hash,
                "model_digest": info.model_digest,
            }
            done = await replays.replay(campaign, trial_id, trial.seed)
        except NotFound as exc:
            return JSONResponse({"error": str(exc)}, status_code=404)
        except ReplayBusyError as exc:
            return JSONResponse({"error": str(exc)}, status_code=503)
        except (UsageError, ReplayError) as exc:
            return JSONResponse({"error": str(exc)}, status_code=400)
        except CampaignError as exc:
            return JSONResponse({"error": str(exc)[:500]}, status_code=503)
        return JSONResponse(
            {
                "trial": trial_id,
                "url": f"/replays/{done.key}.gif",
                "frames": done.frames,
                "verdict": done.verdict,
                "message": done.message,
                "cached": done.cached,
                "where": trial.where,
            }
        )

    def replay_gif(request: Request) -> Response:
        path = replays.gif(request.path_params["key"])
        if path is None:
            raise HTTPException(404, "no such replay")
        return FileResponse(path, media_type="image/gif", headers={"cache-control": "max-age=86400"})

    def plotly_file(request: Request) -> Response:
        return FileResponse(plotly, media_type="text/javascript", headers={"cache-control": "max-age=86400"})

    # --- errors ---------------------------------------------------------------------------------------

    async def not_found(request: Request, exc: Exception) -> Response:
        status = getattr(exc, "status_code", 404)
        detail = getattr(exc, "detail", "") or "no such page"
        if request.url.path.startswith("/api/"):
            return JSONResponse({"error": str(detail)}, status_code=status)
        return render(
            "error.html", status, title="Not found" if status == 404 else "Error", message=str(detail)
        )

    async def internal_error(request: Request, exc: Exception) -> Response:
        log.error("internal error on %s:\n%s", request.url.path, "".join(traceback.format_exception(exc)))
        message = f"internal error: {type(exc).__name__} (the server's log has the traceback)"
        if request.url.path.startswith("/api/"):
            return JSONResponse({"error": message}, status_code=500)
        return render("error.html", 500, title="Internal error", message=message)

    routes = [
        Route("/", page(index)),
        Route("/campaign/{name}", page(campaign_page)),
        Route("/compare", page(compare_page)),
        Route("/api/campaigns", api(api_campaigns)),
        Route("/api/campaigns/{name}/live", api(api_live)),
        Route("/api/campaigns/{name}/figures", api(api_figures)),
        Route("/api/campaigns/{name}/heatmap", api(api_heatmap)),
        Route("/api/campaigns/{name}/trials", api(api_trials)),
        Route("/api/campaigns/{name}/replay/{trial_id:int}", api_replay),
        Route("/api/compare", api(api_compare)),
        Route("/replays/{key}.gif", replay_gif),
        Route("/static/plotly.min.js", plotly_file),
        Mount("/static", StaticFiles(directory=package_folder("static")), name="static"),
    ]
    middleware = [Middleware(_SecurityHeaders)]
    if allowed_hosts is not None:
        middleware.append(Middleware(TrustedHostMiddleware, allowed_hosts=allowed_hosts))
    handlers: dict[Any, Callable[[Request, Exception], Awaitable[Response]]] = {
        HTTPException: not_found,
        Exception: internal_error,
    }
    return Starlette(routes=routes, middleware=middleware, exception_handlers=handlers)
