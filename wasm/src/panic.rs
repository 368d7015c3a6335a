//! The panic hook: a panic should never happen, and when it does the JS
//! side learns why instead of seeing only "unreachable executed".

use std::sync::Mutex;

use wasm_bindgen::prelude::*;

/// The message of the last panic, until [`take_panic_message`] takes it.
static LAST_PANIC: Mutex<Option<String>> = Mutex::new(None);

fn report(info: &std::panic::PanicHookInfo<'_>) {
    let message = info.to_string();
    web_sys::console::error_1(&format!("nexus-wasm panicked: {message}").into());
    if let Ok(mut last) = LAST_PANIC.lock() {
        *last = Some(message);
    }
}

/// Runs when the module is instantiated.
#[wasm_bindgen(start)]
fn start() {
    std::panic::set_hook(Box::new(report));
}

/// The message of the last panic (and forgets it), or `undefined`.
#[wasm_bindgen(js_name = takePanicMessage)]
pub fn take_panic_message() -> Option<String> {
    LAST_PANIC.lock().ok().and_then(|mut last| last.take())
}

/// Panics with `message`. It exists only so that tests can check the panic
/// path end to end (hook, message, JS error, instance replaced); nothing
/// else calls it.
#[wasm_bindgen(js_name = __testPanic)]
pub fn test_panic(message: &str) {
    panic!("{message}");
}
