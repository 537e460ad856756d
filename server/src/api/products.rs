//! Products: `/api/v1/products`; a product a job used is kept.

use crate::error::AppResult;
use crate::extract::{ApiJson, Id};
use crate::service::products::{self, ProductBody, ProductView};
use crate::state::AppState;
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;

/// `POST /api/v1/products`
pub(crate) async fn create(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<ProductBody>,
) -> AppResult<(StatusCode, Json<ProductView>)> {
    Ok((
        StatusCode::CREATED,
        Json(products::create(&state, &body).await?),
    ))
}

/// `GET /api/v1/products`
pub(crate) async fn list(State(state): State<AppState>) -> AppResult<Json<Vec<ProductView>>> {
    let rows = crate::db::products::list(&state.db.read).await?;
    Ok(Json(rows.iter().map(ProductView::from).collect()))
}

/// `GET /api/v1/products/{id}`
pub(crate) async fn get(State(state): State<AppState>, Id(id): Id) -> AppResult<Json<ProductView>> {
    Ok(Json(ProductView::from(&products::load(&state, id).await?)))
}

/// `PUT /api/v1/products/{id}`: the name may always change, the contents only while no
/// job names the product.
pub(crate) async fn update(
    State(state): State<AppState>,
    Id(id): Id,
    ApiJson(body): ApiJson<ProductBody>,
) -> AppResult<Json<ProductView>> {
    Ok(Json(products::update(&state, id, &body).await?))
}

/// `DELETE /api/v1/products/{id}`: 409 naming the job when one used it.
pub(crate) async fn delete(State(state): State<AppState>, Id(id): Id) -> AppResult<StatusCode> {
    products::delete(&state, id).await?;
    Ok(StatusCode::NO_CONTENT)
}
