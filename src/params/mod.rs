//! Parameters: the one table that defines every parameter, the store that
//! holds their values, and the `NAME VALUE` file format.

pub mod file;
pub mod metadata;
pub mod store;
pub mod table;
pub mod worlds;

pub use store::ParamStore;
pub use table::{ParamDef, ParamKind, P, TABLE};
pub use worlds::World;
