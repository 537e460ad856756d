//! The pages' languages: English, German and Chinese (docs/pages.md, "Languages").
//!
//! Every word a page shows is a message of a Project Fluent catalogue,
//! `web/i18n/<language>/*.ftl`, built into the binary. The templates ask for theirs with
//! [`t`] and its kin; the scripts get the `js-*.ftl` messages from
//! `/static/i18n/<language>.js` and read them with Fluent's own JavaScript library
//! (`web/static/vendor/fluent-bundle.js`), so both sides share one catalogue format. A
//! message a catalogue lacks falls back to English; the tests keep every catalogue
//! holding every message with the same variables.
//!
//! A request's language is the `wg_lang` cookie the pages' language switch sets, else the
//! first language of the browser's `Accept-Language` the pages have, else English. The
//! middleware [`choose`] holds it for the request's task, so a page renders in it
//! without every handler passing it on.

use axum::extract::Request;
use axum::http::{HeaderMap, header};
use axum::middleware::Next;
use axum::response::Response;
use fluent_templates::fluent_bundle::FluentValue;
use fluent_templates::{Loader, static_loader};
use std::borrow::Cow;
use std::collections::HashMap;
use std::fmt::Display;
use unic_langid::LanguageIdentifier;
use wheelgrid_core::units::Units;

static_loader! {
    static CATALOGUES = {
        locales: "../web/i18n",
        fallback_language: "en",
        // No Unicode isolation marks around arguments: the pages are left to right, and
        // the tests read the text.
        customise: |bundle| bundle.set_use_isolating(false),
    };
}

/// A language the pages read in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lang {
    /// English, the fallback.
    En,
    /// German.
    De,
    /// Chinese (simplified).
    Zh,
}

/// The cookie the language switch sets.
pub const COOKIE: &str = "wg_lang";

impl Lang {
    /// Every language, in the switch's order.
    pub const ALL: [Lang; 3] = [Lang::En, Lang::De, Lang::Zh];

    /// The language's tag, as `lang` attributes, the cookie and the catalogue's
    /// directory give it.
    pub fn code(self) -> &'static str {
        match self {
            Lang::En => "en",
            Lang::De => "de",
            Lang::Zh => "zh",
        }
    }

    /// The language's name in itself, as the switch offers it.
    pub fn name(self) -> &'static str {
        match self {
            Lang::En => "English",
            Lang::De => "Deutsch",
            Lang::Zh => "中文",
        }
    }

    /// The language whose code is exactly `code`.
    pub fn of_code(code: &str) -> Option<Lang> {
        Lang::ALL.into_iter().find(|l| l.code() == code)
    }

    /// The language of tag `tag` (`de`, `de-AT`, `zh-Hans-CN`), if the pages have it.
    pub fn of_tag(tag: &str) -> Option<Lang> {
        let primary = tag.trim().split(['-', '_']).next()?.to_ascii_lowercase();
        Lang::ALL.into_iter().find(|l| l.code() == primary)
    }

    /// The language a request asks for: its cookie, else its `Accept-Language`, else
    /// English.
    pub fn of_request(headers: &HeaderMap) -> Lang {
        crate::auth::cookie(headers, COOKIE)
            .and_then(Lang::of_code)
            .or_else(|| {
                headers
                    .get(header::ACCEPT_LANGUAGE)
                    .and_then(|v| v.to_str().ok())
                    .and_then(preferred)
            })
            .unwrap_or(Lang::En)
    }

    fn id(self) -> LanguageIdentifier {
        self.code().parse().expect("a valid language tag")
    }
}

/// The first language of an `Accept-Language` value the pages have, by its weight
/// (`q`), the earlier first among equals.
fn preferred(accept: &str) -> Option<Lang> {
    let mut offered: Vec<(f32, Lang)> = accept
        .split(',')
        .filter_map(|item| {
            let mut parts = item.split(';');
            let lang = Lang::of_tag(parts.next()?)?;
            let q = parts
                .find_map(|p| p.trim().strip_prefix("q="))
                .map_or(Some(1.0), |q| q.trim().parse::<f32>().ok())?;
            (q > 0.0).then_some((q, lang))
        })
        .collect();
    // A stable sort keeps the browser's order among equal weights.
    offered.sort_by(|a, b| b.0.total_cmp(&a.0));
    offered.first().map(|(_, lang)| *lang)
}

tokio::task_local! {
    static CURRENT: Lang;
}

/// Holds the request's language while it is answered.
pub(crate) async fn choose(request: Request, next: Next) -> Response {
    let lang = Lang::of_request(request.headers());
    CURRENT.scope(lang, next.run(request)).await
}

/// Runs `f`, synchronous work for a request (on an office thread), in `lang`.
pub fn within<T>(lang: Lang, f: impl FnOnce() -> T) -> T {
    CURRENT.sync_scope(lang, f)
}

/// The language of the request being answered (English outside one).
pub fn current() -> Lang {
    CURRENT.try_with(|l| *l).unwrap_or(Lang::En)
}

/// Message `key` in the request's language.
pub fn t(key: &str) -> String {
    CATALOGUES.lookup(&current().id(), key)
}

/// Message `key` with its variables `args`, in the request's language.
pub fn t_with(key: &str, args: &[(&str, FluentValue<'static>)]) -> String {
    let args: HashMap<Cow<'static, str>, FluentValue<'static>> = args
        .iter()
        .map(|(name, value)| (Cow::Owned(name.to_string()), value.clone()))
        .collect();
    CATALOGUES.lookup_with_args(&current().id(), key, &args)
}

/// Message `key` with its variables as text.
pub fn ta(key: &str, args: &[(&str, &dyn Display)]) -> String {
    let args: Vec<(&str, FluentValue<'static>)> = args
        .iter()
        .map(|(name, value)| (*name, FluentValue::from(value.to_string())))
        .collect();
    t_with(key, &args)
}

/// Message `key` with one variable, `name`, as text.
pub fn t1(key: &str, name: &str, value: impl Display) -> String {
    t_with(key, &[(name, FluentValue::from(value.to_string()))])
}

/// Message `key` with two variables as text.
pub fn t2(key: &str, n1: &str, v1: impl Display, n2: &str, v2: impl Display) -> String {
    t_with(
        key,
        &[
            (n1, FluentValue::from(v1.to_string())),
            (n2, FluentValue::from(v2.to_string())),
        ],
    )
}

/// Message `key` whose variable `count` is a number, for the language's plural forms
/// (`{ $count -> [one] ... *[other] ... }`).
pub fn tn(key: &str, count: impl Into<f64>) -> String {
    t_with(key, &[("count", FluentValue::from(count.into()))])
}

/// What the templates call: askama reads `{{ t("key") }}` as `self.t("key")`, so this
/// trait, in scope where a template is derived, gives every template the messages.
pub trait Words {
    /// [`t`].
    fn t(&self, key: &str) -> String {
        t(key)
    }

    /// [`t1`].
    fn t1(&self, key: &str, name: &str, value: impl Display) -> String {
        t1(key, name, value)
    }

    /// [`t2`].
    fn t2(&self, key: &str, n1: &str, v1: impl Display, n2: &str, v2: impl Display) -> String {
        t2(key, n1, v1, n2, v2)
    }

    /// [`tn`].
    fn tn(&self, key: &str, count: impl Into<f64>) -> String {
        tn(key, count)
    }

    /// The request's language.
    fn current(&self) -> Lang {
        current()
    }

    /// Every language, for the switch.
    fn langs(&self) -> [Lang; 3] {
        Lang::ALL
    }

    /// Every choice of units with its words, for the header's units switch.
    fn unit_choices(&self) -> [(Units, String); 3] {
        Units::ALL.map(|u| (u, t(&format!("units-{}", u.as_str()))))
    }
}

impl<T: ?Sized> Words for T {}

/// The scripts' messages: each `js-*.ftl` file, in English, German and Chinese.
macro_rules! script_catalogues {
    ($($file:literal),* $(,)?) => {
        &[$([
            include_str!(concat!("../../web/i18n/en/", $file)),
            include_str!(concat!("../../web/i18n/de/", $file)),
            include_str!(concat!("../../web/i18n/zh/", $file)),
        ]),*]
    };
}

const SCRIPT_MESSAGES: &[[&str; 3]] = script_catalogues!(
    "js-app.ftl",
    "js-field.ftl",
    "js-calibration.ftl",
    "js-implement.ftl",
    "js-jobs.ftl",
    "js-job.ftl",
    "js-map.ftl",
    "js-warnings.ftl",
    "js-notes.ftl",
);

/// `/static/i18n/<language>.js`: the scripts' catalogue, English then the language's own
/// (which wins where both have a message), for `web/static/app.js` to read with Fluent.
pub fn script(lang: Lang) -> String {
    let column = Lang::ALL.iter().position(|l| *l == lang).unwrap_or(0);
    let english: String = SCRIPT_MESSAGES.iter().map(|f| f[0]).collect();
    let own: String = SCRIPT_MESSAGES.iter().map(|f| f[column]).collect();
    format!(
        "window.WG_LANG = {};\nwindow.WG_MESSAGES = [{}, {}];\n",
        serde_json::Value::from(lang.code()),
        serde_json::Value::from(english),
        serde_json::Value::from(own),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;
    use fluent_syntax::ast;
    use std::collections::{BTreeMap, BTreeSet};
    use std::path::{Path, PathBuf};

    fn web() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../web")
    }

    /// Every message of a language's catalogue: `file/id` and the variables it uses.
    fn catalogue(lang: Lang) -> BTreeMap<String, BTreeSet<String>> {
        let dir = web().join("i18n").join(lang.code());
        let mut messages = BTreeMap::new();
        for entry in std::fs::read_dir(&dir).expect("the catalogue's directory") {
            let path = entry.expect("an entry").path();
            let file = path.file_name().unwrap().to_string_lossy().to_string();
            let text = std::fs::read_to_string(&path).expect("a catalogue");
            let resource = fluent_syntax::parser::parse(text.as_str())
                .unwrap_or_else(|(_, errors)| panic!("{}: {errors:?}", path.display()));
            for entry in resource.body {
                if let ast::Entry::Message(m) = entry {
                    let mut vars = BTreeSet::new();
                    if let Some(p) = &m.value {
                        pattern_vars(p, &mut vars);
                    }
                    for a in &m.attributes {
                        pattern_vars(&a.value, &mut vars);
                    }
                    let id = format!("{file}/{}", m.id.name);
                    assert!(messages.insert(id.clone(), vars).is_none(), "{id} twice");
                }
            }
        }
        messages
    }

    fn pattern_vars(p: &ast::Pattern<&str>, vars: &mut BTreeSet<String>) {
        for element in &p.elements {
            if let ast::PatternElement::Placeable { expression } = element {
                expression_vars(expression, vars);
            }
        }
    }

    fn expression_vars(e: &ast::Expression<&str>, vars: &mut BTreeSet<String>) {
        match e {
            ast::Expression::Inline(i) => inline_vars(i, vars),
            ast::Expression::Select { selector, variants } => {
                inline_vars(selector, vars);
                for v in variants {
                    pattern_vars(&v.value, vars);
                }
            }
        }
    }

    fn inline_vars(i: &ast::InlineExpression<&str>, vars: &mut BTreeSet<String>) {
        match i {
            ast::InlineExpression::VariableReference { id } => {
                vars.insert(id.name.to_string());
            }
            ast::InlineExpression::Placeable { expression } => expression_vars(expression, vars),
            ast::InlineExpression::FunctionReference { arguments, .. } => {
                for a in &arguments.positional {
                    inline_vars(a, vars);
                }
            }
            _ => {}
        }
    }

    #[test]
    fn every_catalogue_has_every_message_with_the_same_variables() {
        let english = catalogue(Lang::En);
        assert!(!english.is_empty());
        for lang in [Lang::De, Lang::Zh] {
            let other = catalogue(lang);
            let missing: Vec<&String> =
                english.keys().filter(|k| !other.contains_key(*k)).collect();
            let extra: Vec<&String> = other.keys().filter(|k| !english.contains_key(*k)).collect();
            assert!(missing.is_empty(), "{lang:?} lacks {missing:?}");
            assert!(
                extra.is_empty(),
                "{lang:?} has messages English lacks: {extra:?}"
            );
            for (id, vars) in &english {
                assert_eq!(
                    &other[id], vars,
                    "{lang:?} {id}: other variables than English"
                );
            }
        }
    }

    /// The message ids a source asks for: the string literal after each of `calls`.
    fn asked_for(text: &str, calls: &[&str]) -> Vec<String> {
        let mut ids = Vec::new();
        for call in calls {
            for (at, _) in text.match_indices(call) {
                let before = text[..at].chars().next_back();
                if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
                    continue;
                }
                let rest = &text[at + call.len()..];
                if let Some(end) = rest.find('"') {
                    ids.push(rest[..end].to_string());
                }
            }
        }
        ids
    }

    #[test]
    fn every_message_a_template_or_script_asks_for_is_in_the_catalogue() {
        let english: BTreeSet<String> = catalogue(Lang::En)
            .into_keys()
            .map(|k| k.split_once('/').unwrap().1.to_string())
            .collect();
        let mut asked = 0;
        for (dir, calls) in [
            ("templates", &["t(\"", "t1(\"", "t2(\"", "tn(\""][..]),
            ("static", &["wg.t(\""][..]),
        ] {
            for entry in std::fs::read_dir(web().join(dir)).expect("a directory") {
                let path = entry.expect("an entry").path();
                let Ok(text) = std::fs::read_to_string(&path) else {
                    continue;
                };
                for id in asked_for(&text, calls) {
                    asked += 1;
                    assert!(
                        english.contains(&id),
                        "{}: no message {id:?}",
                        path.display()
                    );
                }
            }
        }
        assert!(
            asked > 0,
            "the pages ask for their words from the catalogue"
        );
    }

    fn headers(pairs: &[(header::HeaderName, &str)]) -> HeaderMap {
        let mut h = HeaderMap::new();
        for (name, value) in pairs {
            h.append(name, HeaderValue::from_str(value).expect("a header"));
        }
        h
    }

    #[tokio::test]
    async fn a_message_reads_in_the_requests_language_and_english_outside_one() {
        assert_eq!(t("nav-fields"), "Fields");
        let in_lang = |lang| CURRENT.scope(lang, async { t("nav-fields") });
        assert_eq!(in_lang(Lang::De).await, "Felder");
        assert_eq!(in_lang(Lang::Zh).await, "地块");
        assert_eq!(tn("srv-days-ago", 3.0), "3 days ago");
        let days = |lang, n: f64| CURRENT.scope(lang, async move { tn("srv-days-ago", n) });
        assert_eq!(days(Lang::De, 1.0).await, "vor 1 Tag");
        assert_eq!(days(Lang::De, 2.0).await, "vor 2 Tagen");
        assert_eq!(days(Lang::Zh, 2.0).await, "2 天前");
        let script = script(Lang::De);
        assert!(script.starts_with("window.WG_LANG = \"de\";"), "{script}");
    }

    #[test]
    fn the_cookie_wins_then_the_browsers_first_language_the_pages_have() {
        use header::{ACCEPT_LANGUAGE, COOKIE as CK};
        let of = |pairs: &[(header::HeaderName, &str)]| Lang::of_request(&headers(pairs));
        assert_eq!(of(&[]), Lang::En);
        assert_eq!(
            of(&[(ACCEPT_LANGUAGE, "de-DE,de;q=0.9,en;q=0.8")]),
            Lang::De
        );
        assert_eq!(of(&[(ACCEPT_LANGUAGE, "zh-CN,zh;q=0.9")]), Lang::Zh);
        assert_eq!(
            of(&[(ACCEPT_LANGUAGE, "fr-FR,de;q=0.5,zh;q=0.7")]),
            Lang::Zh
        );
        assert_eq!(of(&[(ACCEPT_LANGUAGE, "fr, nl;q=0.9")]), Lang::En);
        assert_eq!(of(&[(ACCEPT_LANGUAGE, "de;q=0, en")]), Lang::En);
        assert_eq!(of(&[(ACCEPT_LANGUAGE, "de;q=oops, zh")]), Lang::Zh);
        assert_eq!(
            of(&[(ACCEPT_LANGUAGE, "de-DE"), (CK, "a=1; wg_lang=zh")]),
            Lang::Zh
        );
        assert_eq!(
            of(&[(ACCEPT_LANGUAGE, "de-DE"), (CK, "wg_lang=xx")]),
            Lang::De
        );
    }
}
