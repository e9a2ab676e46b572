pub mod rogue;
