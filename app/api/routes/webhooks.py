"""``/webhooks``: outbound webhook registration and its deliveries (admin only: a webhook's URL
and its delivery history are configuration, not fleet data)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Response, status

from app.api.deps import AdminAccess, DbDep, SettingsDep
from app.api.openapi import error_responses
from app.api.strict_json_route import StrictJSONRoute
from app.schemas.identifiers import ID_PATTERN, MAX_OFFSET
from app.schemas.webhook import DeliveryOut, WebhookDetail, WebhookIn, WebhookPage
from app.services import webhooks as service

router = APIRouter(prefix="/webhooks", tags=["webhooks"], route_class=StrictJSONRoute)
WebhookId = Annotated[str, Path(pattern=ID_PATTERN)]
NOT_REGISTERED = error_responses(404, what={404: "the webhook is not registered"})


@router.put("/{webhook_id}", response_model=WebhookDetail,
            responses={201: {"model": WebhookDetail, "description": "registered"},
                       **error_responses(409, what={409: "registered concurrently by another request; retry"}),
                       **error_responses(422, what={422: "url not http(s), its host not allowed, secret not "
                                                         "whsec_ + base64 of 24-64 bytes, or an unknown event "
                                                         "type: detail names the field"})})
def put_webhook(webhook_id: WebhookId, body: WebhookIn, _: AdminAccess, db: DbDep, settings: SettingsDep,
                response: Response) -> dict:
    """Register (201) or change (200) a webhook; the secret is never returned."""
    view, created = service.put_webhook(db, settings, webhook_id=webhook_id, url=body.url, secret=body.secret,
                                        events=list(body.events))
    response.status_code = status.HTTP_201_CREATED if created else status.HTTP_200_OK
    return view


@router.get("", response_model=WebhookPage)
def list_webhooks(_: AdminAccess, db: DbDep) -> dict:
    return service.list_webhooks(db)


@router.get("/{webhook_id}", response_model=WebhookDetail, responses=NOT_REGISTERED)
def get_webhook(webhook_id: WebhookId, _: AdminAccess, db: DbDep) -> dict:
    """The webhook with its latest deliveries and dead letters."""
    return service.get_webhook(db, webhook_id=webhook_id)


@router.delete("/{webhook_id}", status_code=status.HTTP_204_NO_CONTENT, responses=NOT_REGISTERED)
def delete_webhook(webhook_id: WebhookId, _: AdminAccess, db: DbDep) -> Response:
    """Remove the webhook and its deliveries (pending ones are not sent)."""
    service.delete_webhook(db, webhook_id=webhook_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.post("/{webhook_id}/deliveries/{delivery_id}/retry", response_model=DeliveryOut,
             responses={**error_responses(404, what={404: "the webhook or the delivery does not exist"}),
                        **error_responses(409, what={409: "the delivery is still pending"})})
def retry_delivery(webhook_id: WebhookId, delivery_id: Annotated[int, Path(ge=1, le=MAX_OFFSET)], _: AdminAccess,
                   db: DbDep) -> dict:
    """Send a dead (or delivered) delivery again, from its first try, with the same webhook-id."""
    return service.retry_delivery(db, webhook_id=webhook_id, delivery_id=delivery_id)
