//! The way back from an asset: [`edit`] changes its weight curves (optionally propagating the
//! change through the model's hierarchy), [`reconstruct`] rebuilds the mocap from its weights,
//! and [`diff`] compares two assets by meaning. All three read an asset through the glTF layer
//! and depend on [`crate::asset`], never on the build stage.

pub mod diff;
pub mod edit;
pub mod reconstruct;

/// Why propagation is refused on an asset of a user's rig (`path`), with how to go on: it works
/// through the hierarchy of orthoblend's own region blendshapes, which a rig's shapes lack.
pub(crate) fn no_propagation_on_rig(path: &std::path::Path, instead: &str) -> crate::Error {
    crate::Error::Invalid(format!(
        "{}: propagation applies to orthoblend's own blendshapes; a rig's shapes have no hierarchy to propagate \
         through ({instead})",
        path.display()
    ))
}
