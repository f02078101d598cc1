#include "raf/sqlite.hpp"

#include <sqlite3.h>

#include <utility>

namespace raf::sqlite {

Statement::Statement(sqlite3* db, const char* sql) {
  if (!db || sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr) != SQLITE_OK) {
    sqlite3_finalize(stmt_);
    stmt_ = nullptr;
  }
}

Statement::Statement(const Database& db, const char* sql) : Statement(db.handle(), sql) {}

Statement::~Statement() {
  sqlite3_finalize(stmt_);
}

void Statement::bind(int i, std::int64_t v) {
  sqlite3_bind_int64(stmt_, i, v);
}

void Statement::bind(int i, double v) {
  sqlite3_bind_double(stmt_, i, v);
}

void Statement::bind(int i, const std::string& v) {
  sqlite3_bind_text(stmt_, i, v.c_str(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
}

void Statement::bind_null(int i) {
  sqlite3_bind_null(stmt_, i);
}

void Statement::bind_value(int i, sqlite3_value* v) {
  sqlite3_bind_value(stmt_, i, v);
}

void Statement::reset() {
  sqlite3_reset(stmt_);
  sqlite3_clear_bindings(stmt_);
}

int Statement::step() {
  return stmt_ ? sqlite3_step(stmt_) : SQLITE_MISUSE;
}

int Statement::columns() const {
  return sqlite3_column_count(stmt_);
}

sqlite3_value* Statement::value(int col) const {
  return sqlite3_column_value(stmt_, col);
}

std::int64_t Statement::int64(int col) const {
  return sqlite3_column_int64(stmt_, col);
}

double Statement::real(int col) const {
  return sqlite3_column_double(stmt_, col);
}

bool Statement::is_null(int col) const {
  return sqlite3_column_type(stmt_, col) == SQLITE_NULL;
}

std::string Statement::text(int col) const {
  const auto* p = sqlite3_column_text(stmt_, col);
  return p ? reinterpret_cast<const char*>(p) : "";
}

Result<Database> Database::open(const std::filesystem::path& file, const std::string& label,
                                Durability durability) {
  sqlite3* db = nullptr;
  if (sqlite3_open(file.c_str(), &db) != SQLITE_OK) {
    Error e = make_error(label + " " + file.string() + ": " +
                         (db ? sqlite3_errmsg(db) : "out of memory"));
    sqlite3_close(db);
    return e;
  }
  Database out(db, label);
  sqlite3_busy_timeout(db, 2000);
  if (durability == Durability::Journal) {
    for (const char* pragma : {"PRAGMA journal_mode=WAL;", "PRAGMA synchronous=FULL;"}) {
      if (auto st = out.exec(pragma); !st)
        return make_error(st.error().message + " (" + file.string() + ")");
    }
  }
  return out;
}

Result<Database> Database::open_read_only(const std::filesystem::path& file,
                                          const std::string& label) {
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(file.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    Error e = make_error(label + " " + file.string() + ": " +
                         (db ? sqlite3_errmsg(db) : "out of memory"));
    sqlite3_close(db);
    return e;
  }
  return Database(db, label);
}

Database::Database(Database&& other) noexcept
    : db_(std::exchange(other.db_, nullptr)), label_(std::move(other.label_)) {}

Database& Database::operator=(Database&& other) noexcept {
  if (this != &other) {
    sqlite3_close(db_);
    db_ = std::exchange(other.db_, nullptr);
    label_ = std::move(other.label_);
  }
  return *this;
}

Database::~Database() {
  sqlite3_close(db_);
}

Status Database::exec(const std::string& sql) const {
  char* msg = nullptr;
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &msg) != SQLITE_OK) {
    std::string text = msg ? msg : last_message();
    sqlite3_free(msg);
    return make_error(label_ + ": " + text);
  }
  return Ok{};
}

std::string Database::last_message() const {
  return db_ ? sqlite3_errmsg(db_) : "no database";
}

Error Database::error(const std::string& what) const {
  return make_error(label_ + ": " + what + ": " + last_message());
}

}  // namespace raf::sqlite
