//! `orthoblend studio`: the paper's interactive editor as a local web page. A [`Session`] holds
//! the asset and the edit (operations and propagation settings, with undo and redo); the
//! `server` (the `server` feature, on by default) answers the page's small JSON API on 127.0.0.1 only, for requests that carry the
//! session's token; the page (HTML, JavaScript and CSS in `web/`, embedded in the binary) draws
//! the face with WebGL2 and edits through the API, so every edit is computed by the same library
//! code as `orthoblend edit`. A rig asset (`build --rig`) is edited by its shapes, in the rig's
//! own weights and ranges, grouped by name; propagation applies to orthoblend's own blendshapes.

mod groups;
#[cfg(feature = "server")]
mod http;
#[cfg(feature = "server")]
pub mod server;
pub mod session;

pub use groups::RegionInfo;
#[cfg(feature = "server")]
pub use http::read_request;
#[cfg(feature = "server")]
pub use server::{Guard, Reply, Request, Server};
pub use session::recovery;
pub use session::{Info, OpSpec, Open, Recovery, RecoveryView, Session, Settings, View};
