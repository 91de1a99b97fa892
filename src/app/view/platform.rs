//! The few things that differ between the web and the desktop: saving a file,
//! the URL fragment, and reading a file the user picks.

use std::cell::RefCell;
use std::rc::Rc;

use crate::app::commands::Command;

/// Commands produced outside a frame (file reads finishing on the web).
pub type Inbox = Rc<RefCell<Vec<Command>>>;

thread_local! {
    /// Commands from the page's scripts (the scripting hook, the screen-reader
    /// mirror) for the app, applied after its next frame with its own.
    static SCRIPT: RefCell<Vec<Command>> = const { RefCell::new(Vec::new()) };
}

/// Queues a command from the page's scripts for the app's next frame.
pub fn queue_from_script(command: Command) {
    SCRIPT.with(|s| s.borrow_mut().push(command));
}

/// Takes the commands the page's scripts queued.
pub fn take_script() -> Vec<Command> {
    SCRIPT.with(|s| std::mem::take(&mut *s.borrow_mut()))
}

/// Offers `bytes` as a download (web) or writes them to the working directory
/// (desktop); returns where they went.
#[cfg(not(target_arch = "wasm32"))]
pub fn save_file(name: &str, _mime: &str, bytes: &[u8]) -> Result<String, String> {
    let path = std::env::current_dir().map(|d| d.join(name)).unwrap_or_else(|_| name.into());
    std::fs::write(&path, bytes).map_err(|e| format!("could not write {}: {e}", path.display()))?;
    Ok(path.display().to_string())
}

/// Offers `bytes` as a download (web) or writes them to the working directory
/// (desktop); returns where they went.
#[cfg(target_arch = "wasm32")]
pub fn save_file(name: &str, mime: &str, bytes: &[u8]) -> Result<String, String> {
    use wasm_bindgen::JsCast;
    let fail = |what: &str| format!("could not offer {name} for download ({what})");
    let window = web_sys::window().ok_or_else(|| fail("no window"))?;
    let document = window.document().ok_or_else(|| fail("no document"))?;
    let array = js_sys::Uint8Array::from(bytes);
    let parts = js_sys::Array::of1(&array);
    let options = web_sys::BlobPropertyBag::new();
    options.set_type(mime);
    let blob = web_sys::Blob::new_with_u8_array_sequence_and_options(&parts, &options).map_err(|_| fail("blob"))?;
    let url = web_sys::Url::create_object_url_with_blob(&blob).map_err(|_| fail("url"))?;
    let anchor = document
        .create_element("a")
        .ok()
        .and_then(|e| e.dyn_into::<web_sys::HtmlAnchorElement>().ok())
        .ok_or_else(|| fail("link"))?;
    anchor.set_href(&url);
    anchor.set_download(name);
    anchor.click();
    let _ = web_sys::Url::revoke_object_url(&url);
    Ok(format!("{name} (download)"))
}

/// The page's URL fragment (`#...`), if any.
pub fn url_fragment() -> Option<String> {
    #[cfg(target_arch = "wasm32")]
    {
        web_sys::window().and_then(|w| w.location().hash().ok()).filter(|h| !h.is_empty())
    }
    #[cfg(not(target_arch = "wasm32"))]
    {
        None
    }
}

/// The page's full URL without the fragment (empty natively).
pub fn page_url() -> String {
    #[cfg(target_arch = "wasm32")]
    {
        let href = web_sys::window().and_then(|w| w.location().href().ok()).unwrap_or_default();
        href.split('#').next().unwrap_or_default().to_string()
    }
    #[cfg(not(target_arch = "wasm32"))]
    {
        String::new()
    }
}

/// Sets the page's URL fragment without reloading and without a `hashchange`
/// event (the app already shows what the link says; no-op natively).
pub fn set_url_fragment(_fragment: &str) {
    #[cfg(target_arch = "wasm32")]
    if let Some(history) = web_sys::window().and_then(|w| w.history().ok()) {
        let _ = history.replace_state_with_url(&wasm_bindgen::JsValue::NULL, "", Some(_fragment));
    }
}

/// Follows later changes of the page's URL fragment (a second link of a
/// course page opened in the same tab): each one arrives as a
/// [`Command::LoadLink`] through `inbox` and wakes the app (no-op natively).
pub fn follow_hash_changes(_inbox: &Inbox, _ctx: &egui::Context) {
    #[cfg(target_arch = "wasm32")]
    {
        use wasm_bindgen::JsCast;
        use wasm_bindgen::prelude::Closure;
        let Some(window) = web_sys::window() else { return };
        let (inbox, ctx) = (_inbox.clone(), _ctx.clone());
        let handler = Closure::<dyn FnMut()>::new(move || {
            let hash = web_sys::window().and_then(|w| w.location().hash().ok()).unwrap_or_default();
            if !hash.is_empty() {
                inbox.borrow_mut().push(Command::LoadLink(hash));
                ctx.request_repaint();
            }
        });
        window.set_onhashchange(Some(handler.as_ref().unchecked_ref()));
        // The page's lifetime: the handler stays registered until it closes.
        handler.forget();
    }
}

/// Asks the user for a scenario file: a file dialog on the web (the text
/// arrives later through `inbox`), the fixed file in the working directory on
/// the desktop.
pub fn pick_scenario_file(inbox: &Inbox) -> Result<(), String> {
    #[cfg(not(target_arch = "wasm32"))]
    {
        let name = crate::app::state::share::SCENARIO_FILE;
        let text = std::fs::read_to_string(name).map_err(|e| format!("could not read {name}: {e}"))?;
        inbox.borrow_mut().push(Command::LoadScenarioText(text));
        Ok(())
    }
    #[cfg(target_arch = "wasm32")]
    {
        web_pick(inbox)
    }
}

#[cfg(target_arch = "wasm32")]
fn web_pick(inbox: &Inbox) -> Result<(), String> {
    use wasm_bindgen::JsCast;
    use wasm_bindgen::prelude::Closure;
    let document = web_sys::window().and_then(|w| w.document()).ok_or("no document")?;
    let input = document.create_element("input").map_err(|_| "cannot create a file input")?;
    let _ = input.set_attribute("type", "file");
    let _ = input.set_attribute("accept", ".json,application/json");
    let inbox = inbox.clone();
    let target = input.clone();
    let on_change = Closure::once_into_js(move || {
        let file = js_sys::Reflect::get(&target, &"files".into())
            .ok()
            .and_then(|files| js_sys::Reflect::get(&files, &0.into()).ok())
            .filter(|f| !f.is_undefined());
        let Some(file) = file else { return };
        // A file over the model cap is refused before it is read into memory.
        let size = js_sys::Reflect::get(&file, &"size".into()).ok().and_then(|s| s.as_f64()).unwrap_or(0.0);
        if size > crate::sim::netlist::MAX_NETLIST_BYTES as f64 {
            inbox.borrow_mut().push(Command::ShowError(format!(
                "could not load the file: it is {:.0} kB; a HaemoLab model is at most {} kB",
                size / 1024.0,
                crate::sim::netlist::MAX_NETLIST_BYTES / 1024
            )));
            return;
        }
        let text_fn =
            js_sys::Reflect::get(&file, &"text".into()).ok().and_then(|f| f.dyn_into::<js_sys::Function>().ok());
        let Some(promise) =
            text_fn.and_then(|f| f.call0(&file).ok()).and_then(|p| p.dyn_into::<js_sys::Promise>().ok())
        else {
            return;
        };
        wasm_bindgen_futures::spawn_local(async move {
            let cmd = match wasm_bindgen_futures::JsFuture::from(promise).await {
                Ok(text) => Command::LoadScenarioText(text.as_string().unwrap_or_default()),
                Err(_) => Command::ShowError("the browser could not read the file".into()),
            };
            inbox.borrow_mut().push(cmd);
        });
    });
    let _ = js_sys::Reflect::set(&input, &"onchange".into(), &on_change);
    input.dyn_ref::<web_sys::HtmlElement>().ok_or("not an element")?.click();
    Ok(())
}

/// Reads files dropped on the window into load commands.
pub fn read_dropped(files: Vec<egui::DroppedFileHandle>, inbox: &Inbox) {
    for file in files {
        #[cfg(not(target_arch = "wasm32"))]
        {
            let cmd = match file.bytes() {
                Ok(bytes) => Command::LoadScenarioText(String::from_utf8_lossy(&bytes).into_owned()),
                Err(e) => Command::ShowError(format!("could not read the dropped file: {e}")),
            };
            inbox.borrow_mut().push(cmd);
        }
        #[cfg(target_arch = "wasm32")]
        {
            let inbox = inbox.clone();
            wasm_bindgen_futures::spawn_local(async move {
                let cmd = match file.bytes_async().await {
                    Ok(bytes) => Command::LoadScenarioText(String::from_utf8_lossy(&bytes).into_owned()),
                    Err(e) => Command::ShowError(format!("could not read the dropped file: {e}")),
                };
                inbox.borrow_mut().push(cmd);
            });
        }
    }
}
