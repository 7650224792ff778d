//! A layout suggested from the capture itself: which markers move rigidly with the skull (the
//! head set), which move together (the regions and their components), and which regions drive
//! which (the hierarchy). Each choice keeps the figure that decided it, for the commented file
//! `orthoblend layout suggest` writes.

pub mod choose;
pub mod head;
pub mod regions;
pub mod score;

pub use head::HeadSet;
