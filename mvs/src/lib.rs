//! sherd-mvs
