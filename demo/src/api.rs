//! The demo's client of the server's REST API: what a farm's own tools would call, as
//! the demo's administrator.

use anyhow::{Context as _, bail};
use serde_json::Value;

/// The API at `base`, with an administrator's token.
pub(crate) struct Api {
    http: reqwest::Client,
    /// `http://ADDRESS` of the server.
    pub(crate) base: String,
    token: String,
}

impl Api {
    /// The API at `base` (`http://ADDRESS`), called with `token`.
    pub(crate) fn new(base: String, token: String) -> Api {
        Api {
            http: reqwest::Client::new(),
            base,
            token,
        }
    }

    /// Calls `method path` with a JSON `body`; answers the JSON answer (null when empty),
    /// or an error naming the call and the server's answer when it is not a success.
    pub(crate) async fn call(
        &self,
        method: reqwest::Method,
        path: &str,
        body: Option<Value>,
    ) -> anyhow::Result<Value> {
        let mut request = self
            .http
            .request(method.clone(), format!("{}{path}", self.base))
            .bearer_auth(&self.token);
        if let Some(body) = body {
            request = request.json(&body);
        }
        let response = request
            .send()
            .await
            .with_context(|| format!("{method} {path}"))?;
        let status = response.status();
        let text = response.text().await?;
        if !status.is_success() {
            bail!("{method} {path}: {status}: {text}");
        }
        Ok(if text.is_empty() {
            Value::Null
        } else {
            serde_json::from_str(&text)?
        })
    }

    /// `POST path` with `body`, answering the new resource's `id`.
    pub(crate) async fn create(&self, path: &str, body: Value) -> anyhow::Result<(i64, Value)> {
        let made = self.call(reqwest::Method::POST, path, Some(body)).await?;
        let id = made["id"]
            .as_i64()
            .with_context(|| format!("the id of POST {path}"))?;
        Ok((id, made))
    }
}
