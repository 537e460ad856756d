//! The migrations are embedded by `sqlx::migrate!`, which cargo does not know to watch:
//! without this, a migration added to `migrations/` is left out of an incremental build.
fn main() {
    println!("cargo:rerun-if-changed=../migrations");
}
