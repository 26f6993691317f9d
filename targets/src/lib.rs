//! sherd-targets
