"""A minimal OpenAPI description of the API's routes (``GET /api/v1/openapi.json``)."""

from __future__ import annotations

from starlette.routing import Route


def openapi(routes: list) -> dict:
    """A minimal OpenAPI description: every route, method and summary (the handler's)."""
    paths: dict[str, dict] = {}
    for route in routes:
        if not isinstance(route, Route) or not route.path.startswith("/api"):
            continue
        doc = (route.endpoint.__doc__ or "").strip().splitlines()
        for method in sorted((route.methods or set()) - {"HEAD"}):
            entry = {"summary": doc[0] if doc else route.name}
            entry["responses"] = {"200": {"description": "JSON"}}
            paths.setdefault(route.path.replace(":path", "").replace(":int", ""), {})[
                method.lower()
            ] = entry
    from lipro_core import __version__

    return {
        "openapi": "3.1.0",
        "info": {"title": "LIPRO print server", "version": __version__},
        "components": {
            "securitySchemes": {"key": {"type": "apiKey", "in": "header", "name": "X-Api-Key"}}
        },
        "security": [{"key": []}],
        "paths": paths,
    }
