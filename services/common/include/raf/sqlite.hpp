// The one SQLite layer of the project (the referee's and the clock's
// journals): an owned connection opened with the journals' durability
// settings, and prepared statements that finalise themselves. Errors are
// values naming what was being done and SQLite's reason.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>

#include "raf/result.hpp"

struct sqlite3;
struct sqlite3_stmt;
struct sqlite3_value;

namespace raf::sqlite {

class Database;

// A prepared statement; ok() is false when it did not prepare (the
// database's error() says why). step() returns SQLite's code (SQLITE_ROW,
// SQLITE_DONE, ...).
class Statement {
 public:
  Statement(sqlite3* db, const char* sql);
  Statement(const Database& db, const char* sql);
  ~Statement();
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  bool ok() const { return stmt_ != nullptr; }
  void bind(int i, std::int64_t v);
  void bind(int i, double v);
  void bind(int i, const std::string& v);
  void bind_null(int i);
  void bind_value(int i, sqlite3_value* v);
  void reset();  // for the next step() with new bindings
  int step();
  int columns() const;
  sqlite3_value* value(int col) const;
  std::int64_t int64(int col) const;
  double real(int col) const;
  bool is_null(int col) const;
  std::string text(int col) const;

 private:
  sqlite3_stmt* stmt_ = nullptr;
};

enum class Durability {
  // WAL and synchronous=FULL: a change is on disk when its transaction
  // commits (a power cut loses nothing that was acknowledged).
  Journal,
  // SQLite's defaults (reading, copying).
  Default,
};

class Database {
 public:
  // Opens or creates `file`. `label` starts every error ("journal",
  // "clock journal"). A busy database is waited for up to 2 s.
  static Result<Database> open(const std::filesystem::path& file, const std::string& label,
                               Durability durability = Durability::Journal);
  static Result<Database> open_read_only(const std::filesystem::path& file,
                                         const std::string& label);
  Database(Database&& other) noexcept;
  Database& operator=(Database&& other) noexcept;
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;
  ~Database();

  // Runs one or more statements without results.
  Status exec(const std::string& sql) const;
  // "<label>: <what>: <SQLite's last message>".
  Error error(const std::string& what) const;
  std::string last_message() const;
  sqlite3* handle() const { return db_; }

 private:
  Database(sqlite3* db, std::string label) : db_(db), label_(std::move(label)) {}
  sqlite3* db_ = nullptr;
  std::string label_;
};

}  // namespace raf::sqlite
