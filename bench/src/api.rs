//! Talking to the server's REST API as an administrator, and setting up what a load
//! needs: a field with a prescription, the study's implement, devices and running jobs.

use anyhow::{Context, bail};
use reqwest::Method;
use serde_json::{Value, json};

/// A client of one server with an administrator's token.
#[derive(Debug, Clone)]
pub struct Api {
    http: reqwest::Client,
    base: String,
    token: String,
    /// The servers the bridges connect to, when not only `base`.
    bridges: Vec<String>,
}

/// The bridge endpoint of a server.
fn bridge_url(base: &str) -> String {
    format!("{base}/api/v1/bridge").replacen("http", "ws", 1)
}

impl Api {
    /// A client of `base` (`http://host:port`).
    pub fn new(base: &str, token: &str) -> Api {
        Api {
            http: reqwest::Client::new(),
            base: base.trim_end_matches('/').to_string(),
            token: token.to_string(),
            bridges: Vec::new(),
        }
    }

    /// The token.
    pub fn token(&self) -> &str {
        &self.token
    }

    /// The server's base URL.
    pub fn base(&self) -> &str {
        &self.base
    }

    /// The bridge endpoint's WebSocket URL.
    pub fn bridge_url(&self) -> String {
        bridge_url(&self.base)
    }

    /// The bridge endpoints of every server the bridges connect to.
    pub fn bridge_urls(&self) -> Vec<String> {
        match self.bridges.is_empty() {
            true => vec![self.bridge_url()],
            false => self.bridges.iter().map(|b| bridge_url(b)).collect(),
        }
    }

    /// The same, with the bridges spread over `servers` (several on one database).
    pub fn with_bridges(mut self, servers: &[&str]) -> Api {
        self.bridges = servers
            .iter()
            .map(|s| s.trim_end_matches('/').to_string())
            .collect();
        self
    }

    /// A request with the token, to finish and send.
    pub fn request(&self, method: Method, path: &str) -> reqwest::RequestBuilder {
        self.http
            .request(method, format!("{}{path}", self.base))
            .bearer_auth(&self.token)
    }

    /// A JSON call; an answer that is not a success is an error naming the path.
    pub async fn call(&self, method: Method, path: &str, body: Value) -> anyhow::Result<Value> {
        let request = self
            .http
            .request(method, format!("{}{path}", self.base))
            .bearer_auth(&self.token);
        let request = if body.is_null() {
            request
        } else {
            request.json(&body)
        };
        answer(path, request.send().await?).await
    }

    /// A call with a body of another type.
    pub async fn put_raw(
        &self,
        path: &str,
        content_type: &str,
        body: Vec<u8>,
    ) -> anyhow::Result<Value> {
        let request = self
            .http
            .put(format!("{}{path}", self.base))
            .bearer_auth(&self.token)
            .header("content-type", content_type)
            .body(body);
        answer(path, request.send().await?).await
    }

    /// The study's implement; answers its id. Each is named apart (names are unique).
    pub async fn implement(&self) -> anyhow::Result<i64> {
        static MADE: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let made = MADE.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let implement = self
            .call(
                Method::POST,
                "/api/v1/implements",
                json!({"name": format!("load test {made}"), "working_width_m": 3.6,
                "wheel_diameter_m": 0.62, "sensors": [{"name": "encoder", "pulses_per_rev": 360},
                {"name": "proximity", "pulses_per_rev": 30}], "primary_sensor": "proximity"}),
            )
            .await?;
        implement["id"].as_i64().context("implement id")
    }

    /// A device; answers its id and token.
    pub async fn device(&self, name: &str) -> anyhow::Result<(i64, String)> {
        let device = self
            .call(Method::POST, "/api/v1/devices", json!({ "name": name }))
            .await?;
        Ok((
            device["id"].as_i64().context("device id")?,
            device["token"].as_str().context("token")?.to_string(),
        ))
    }

    /// A running job; answers its id.
    pub async fn job(
        &self,
        name: &str,
        field: i64,
        implement: i64,
        device: i64,
    ) -> anyhow::Result<i64> {
        let job = self
            .call(
                Method::POST,
                "/api/v1/jobs",
                json!({"name": name, "field_id": field, "implement_id": implement,
                "device_id": device, "coefficient": 0.038}),
            )
            .await?;
        job["id"].as_i64().context("job id")
    }

    /// A small field with a uniform prescription, and for each of `devices` bridges a
    /// device and a running job on it; answers the device tokens and job ids.
    pub async fn fleet(&self, devices: usize) -> anyhow::Result<(Vec<String>, Vec<i64>)> {
        let field = self
            .call(
                Method::POST,
                "/api/v1/fields",
                json!({"name": "load test", "cell_length_m": 40,
                "cell_width_m": 3.6, "cells_along": 7, "cells_across": 10}),
            )
            .await?;
        let field = field["id"].as_i64().context("field id")?;
        self.call(
            Method::PUT,
            &format!("/api/v1/fields/{field}/prescription"),
            json!({"default_rate": 150, "cells": []}),
        )
        .await?;
        let implement = self.implement().await?;
        let mut tokens = Vec::with_capacity(devices);
        let mut jobs = Vec::with_capacity(devices);
        for i in 0..devices {
            let (device, token) = self.device(&format!("load {i}")).await?;
            jobs.push(
                self.job(&format!("load {i}"), field, implement, device)
                    .await?,
            );
            tokens.push(token);
        }
        Ok((tokens, jobs))
    }
}

async fn answer(path: &str, response: reqwest::Response) -> anyhow::Result<Value> {
    let status = response.status();
    let text = response.text().await?;
    if !status.is_success() {
        bail!(
            "{path}: {status}: {}",
            text.chars().take(500).collect::<String>()
        );
    }
    Ok(if text.is_empty() {
        Value::Null
    } else {
        serde_json::from_str(&text).unwrap_or(Value::String(text))
    })
}
