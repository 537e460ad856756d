//! Help pages: what a page cannot do on its own and how the office makes it possible,
//! linked from where it is needed (the cab page's keep-awake warning links to
//! `/help/https`).

use super::views::Chrome;
use super::{Page, PageResult, chrome, html};
#[allow(unused_imports)] // The templates call them: `{{ t("key") }}`.
use crate::i18n::Words;
use askama::Template;

/// How to serve https, which the cab page's screen wake lock needs.
#[derive(Template)]
#[template(path = "help_https.html")]
struct HttpsPage {
    chrome: Chrome,
    /// Whether this server is reached over https already.
    https: bool,
}

/// `GET /help/https`.
pub(super) async fn https_page(Page { state, me }: Page) -> PageResult {
    html(HttpsPage {
        chrome: chrome(&me, crate::i18n::t("srv-title-https")),
        https: state.config.https(),
    })
}
